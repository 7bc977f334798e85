"""The per-step draw: a model's outputs and one random number per row -> the next tokens.

Kept apart from :mod:`~chatemg.generators.decoding.sampling` because it is the one part of a
sampling call that the generator picks (the sampler runs any :class:`Draw` it is given) and
the part whose CPU kernels were measured on their own (``benchmarks/kernels.md``). A
:class:`Draw` draws all the randomness of a call up front, one number per (sample, new step,
channel) as one ``(N, steps, n_channels)`` tensor, and turns a row's outputs and its number
into a token. :class:`CategoricalDraw` is ChatEMG's (inverse-CDF sampling of the
temperature-scaled, top-k-truncated distribution the reference samples with
``torch.multinomial``, from uniforms); the variational model's
:class:`~chatemg.generators.variational.GaussianDraw` lives with that model.
"""

from __future__ import annotations

import os
from abc import ABC, abstractmethod
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from functools import cache, partial

import numpy as np
import torch


@cache
def _row_pool(workers: int) -> ThreadPoolExecutor:
    """Threads for numpy's per-row selection, which releases the GIL."""
    return ThreadPoolExecutor(max_workers=workers, thread_name_prefix="kth_largest")


# a forked child inherits the pool but not its threads: work handed to it would wait forever
os.register_at_fork(after_in_child=_row_pool.cache_clear)


def _kth_of_rows(rows: np.ndarray, k: int) -> np.ndarray:
    return np.partition(rows, -k, axis=-1)[:, -k, None]


def kth_largest(x: torch.Tensor, k: int) -> torch.Tensor:
    """The ``k``-th largest value of each row of ``x`` (R, V), as (R, 1).

    On CPU ``torch.topk`` costs more per row than a cached decoding step spends on everything
    else; numpy's introselect gives the same value faster (benchmarks/kernels.md), and the rows
    are split over torch's intra-op threads (numpy lets go of the GIL) so that the cores share
    them.
    """
    if x.device.type != "cpu":
        return torch.topk(x, k, dim=-1, sorted=False).values.amin(dim=-1, keepdim=True)
    rows = x.numpy()
    workers = min(torch.get_num_threads(), len(rows) // 64)
    if workers < 2:
        return torch.from_numpy(_kth_of_rows(rows, k))
    parts = _row_pool(workers).map(partial(_kth_of_rows, k=k), np.array_split(rows, workers))
    return torch.from_numpy(np.concatenate(list(parts)))


def sample_next(
    logits: torch.Tensor,
    uniforms: torch.Tensor,
    temperature: float = 0.8,
    top_k: int | None = 200,
) -> torch.Tensor:
    """Tokens (R,) from logits (R, V), one uniform in [0, 1) per row (R,).

    Keeps the ``top_k`` largest logits (ties at the k-th kept, as the reference), softmax at
    ``temperature``, then the token whose CDF interval holds the uniform. The CDF runs in
    vocabulary order, not sorted order, so logits that differ by float rounding give the same
    token except when a uniform falls within rounding distance of an interval's edge.

    The CDF is the running sum of ``exp(logit - max)`` times a 0/1 keep factor, scaled to
    its total by the uniform: the softmax's division is not needed, and the keep factor is
    float arithmetic (``sign``), which on CPU costs far less than a boolean mask's compare and
    fill over the (R, V) logits (benchmarks/kernels.md).
    """
    x = logits / temperature
    weights = x - x.amax(dim=-1, keepdim=True)
    if top_k is not None and top_k < x.size(-1):
        keep = x.sub_(kth_largest(x, top_k)).sign_().add_(1).clamp_(max=1)  # 1 where >= k-th
        weights = weights.exp_().mul_(keep)
    else:
        weights = weights.exp_()
    cdf = weights.cumsum_(dim=-1)  # (R, V), unnormalised
    tokens = torch.searchsorted(cdf, uniforms[:, None] * cdf[:, -1:], right=True)[:, 0]
    return tokens.clamp_(max=x.size(-1) - 1)


class Draw(ABC):
    """The per-step draw: a model's outputs and one random number per row -> tokens."""

    def noise(
        self,
        n: int,
        steps: int,
        n_channels: int,
        generator: torch.Generator | None,
        device: torch.device,
    ) -> torch.Tensor:
        """All the randomness of a sampling call, (n, steps, n_channels), on ``device``; drawn
        on the generator's device so a CPU generator gives the same draws on any device."""
        where = generator.device if generator is not None else torch.device("cpu")
        return self.random((n, steps, n_channels), generator, where).to(device)

    @abstractmethod
    def random(
        self, shape: tuple[int, ...], generator: torch.Generator | None, device: torch.device
    ) -> torch.Tensor:
        """Independent numbers of ``shape`` from the draw's distribution, on ``device``."""

    @abstractmethod
    def __call__(self, outputs: torch.Tensor, noise: torch.Tensor) -> torch.Tensor:
        """Tokens (R,) int64 from the model's outputs (R, n_outputs) and noise (R,)."""


@dataclass(frozen=True)
class CategoricalDraw(Draw):
    """ChatEMG's draw: :func:`sample_next` from logits, one uniform per row."""

    temperature: float = 0.8
    top_k: int | None = 200

    def __post_init__(self) -> None:
        if self.temperature <= 0:
            raise ValueError(f"temperature must be > 0, got {self.temperature}")

    def random(
        self, shape: tuple[int, ...], generator: torch.Generator | None, device: torch.device
    ) -> torch.Tensor:
        return torch.rand(shape, generator=generator, device=device)  # uniforms in [0, 1)

    def __call__(self, outputs: torch.Tensor, noise: torch.Tensor) -> torch.Tensor:
        return sample_next(outputs, noise, self.temperature, self.top_k)
