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


def rotate_channels(x: ArrayT, r: int) -> ArrayT:
    """``x[..., (c + r) % n]``: rotation ``r`` puts channel ``r`` first (index 0)."""
    return x[..., rotation_order(x.shape[-1], r)]


def flip_channels(x: ArrayT) -> ArrayT:
    """Reverse the channel order (``x[..., ::-1]``), the reference code's handedness flip."""
    return x[..., list(range(x.shape[-1] - 1, -1, -1))]
