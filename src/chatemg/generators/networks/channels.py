"""Electrode permutations: generation rotates channels, training augments with rotations/flips.

The Myo's 8 electrodes sit in a ring, so a rotation of the channel order is another plausible
donning of the armband, and reversing the order mirrors it (the other hand). Both helpers index
the last axis and work on torch tensors and numpy arrays alike.
"""

from __future__ import annotations

from typing import TypeVar

import numpy as np
import torch

ArrayT = TypeVar("ArrayT", torch.Tensor, np.ndarray)


def rotation_order(n_channels: int, r: int) -> list[int]:
    """Channel order of rotation ``r``: position ``c`` reads channel ``(c + r) % n_channels``."""
    return [(c + r) % n_channels for c in range(n_channels)]


def rotation_orders(
    n_channels: int, rotations: int | None = None, flip: bool = False
) -> torch.Tensor:
    """The orders of several variants as a ``(V, n_channels)`` index table: rotations ``0 ..
    rotations - 1`` (all ``n_channels`` by default), then, with ``flip``, the same rotations of
    the mirrored ring (rotation ``r`` read backwards). Row ``v`` lists the source channel of
    each position, as :func:`rotation_order` does for one rotation, which every table is built
    from so that training, generation and scoring rotate the same way."""
    count = n_channels if rotations is None else rotations
    orders = [rotation_order(n_channels, r) for r in range(count)]
    if flip:
        orders += [order[::-1] for order in orders]
    return torch.tensor(orders, dtype=torch.long).reshape(len(orders), n_channels)


def rotate_channels(x: ArrayT, r: int) -> ArrayT:
    """``x[..., (c + r) % n]``: rotation ``r`` puts channel ``r`` first (index 0)."""
    return x[..., rotation_order(x.shape[-1], r)]


def flip_channels(x: ArrayT) -> ArrayT:
    """Reverse the channel order (``x[..., ::-1]``), the reference code's handedness flip."""
    return x[..., list(range(x.shape[-1] - 1, -1, -1))]
