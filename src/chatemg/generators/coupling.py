"""Channels drawn jointly: a Gaussian copula over the eight draws of one step.

The rotation gives every channel of the next step its own predictive distribution and draws
each alone, so the generated changes of two channels at one step are independent given the past;
real ones correlate (0.03-0.12 on the Myo pool: muscles under one armband co-activate). The
coupling keeps each channel's distribution exactly the network's and couples only the random
numbers: the uniform that picks channel ``k``'s value by inverse CDF is ``Phi(z_k)``, where
``z ~ N(0, R)`` over the eight channels. So channel ``k`` is drawn conditioned on the channels
drawn before it at that step (``z_k`` given ``z_0..z_k-1`` is a normal whose mean follows
theirs), the marginals are unchanged (a plain model's draw is the coupling with ``R = I``), and
nothing about the network, its training, its decoding step or its cost changes: the coupling is
the draw's random numbers, made once per sampling call.

``R`` is fitted on the training chunks of the intent by NORTA (normal to anything, Cario and
Nelson 1997): for every channel pair, the normal correlation whose draws, sent through the two
channels' pooled distributions of one-step changes, correlate as the pool's changes do (Pearson,
each chunk demeaned, as ``fidelity.cross_corr_changes`` measures). The normal-score correlation
alone falls short of that: real changes co-burst, and a Gaussian copula on their heavy-tailed
marginals passes on too little of it (benchmarks/coupling_fit.py; docs/method.md §3).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import torch
from scipy.special import ndtr

from chatemg.generators.decoding.draws import CategoricalDraw

#: Normal draws per channel pair in the NORTA search: the fitted correlation's Monte Carlo error
#: is about 1 / sqrt(this), 0.005.
NORTA_DRAWS = 40_000

#: Bisection steps of the NORTA search: the interval (-1, 1) halved to 2e-6.
NORTA_STEPS = 20

#: The smallest eigenvalue the fitted correlation keeps (positive definite, so it factorises).
MIN_EIGENVALUE = 1e-4


def change_correlation(chunks: Sequence[np.ndarray]) -> np.ndarray:
    """(C, C) Pearson correlation of one-step changes, each chunk's changes demeaned and the
    products pooled over chunks (a long chunk counts by its steps)."""
    cross, n_channels = None, chunks[0].shape[1]
    for chunk in chunks:
        d = np.diff(np.asarray(chunk, dtype=np.float64), axis=0)
        d -= d.mean(axis=0)
        cross = d.T @ d if cross is None else cross + d.T @ d
    assert cross is not None
    scale = np.sqrt(np.diag(cross))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cross / np.outer(scale, scale)
    corr = np.nan_to_num(corr)  # a channel that never moves correlates with nothing
    corr[np.diag_indices(n_channels)] = 1.0
    return corr


def _pearson(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise Pearson correlation of (P, M) arrays; 0 for a row without spread."""
    a = a - a.mean(axis=1, keepdims=True)
    b = b - b.mean(axis=1, keepdims=True)
    den = np.sqrt((a * a).sum(axis=1) * (b * b).sum(axis=1))
    return np.divide((a * b).sum(axis=1), den, out=np.zeros(len(a)), where=den > 0)


def _nearest_correlation(matrix: np.ndarray) -> np.ndarray:
    """The matrix with its eigenvalues floored at :data:`MIN_EIGENVALUE`, rescaled to a unit
    diagonal: pairwise NORTA solutions need not make a positive definite whole."""
    values, vectors = np.linalg.eigh((matrix + matrix.T) / 2)
    fixed = (vectors * np.maximum(values, MIN_EIGENVALUE)) @ vectors.T
    scale = np.sqrt(np.diag(fixed))
    return fixed / np.outer(scale, scale)


def fit_coupling(chunks: Sequence[np.ndarray], seed: int) -> np.ndarray:
    """(C, C) normal correlation of the copula, by NORTA on ``chunks`` (the module doc).

    Each channel's marginal is the pool of its one-step changes (sorted: the inverse CDF is an
    index); one set of normal draws, seeded, serves every pair and every bisection step, so the
    search is monotone and the same chunks and seed give the same matrix.
    """
    if not chunks:
        raise ValueError("fit_coupling needs training chunks")
    target = change_correlation(chunks)
    n = target.shape[0]
    changes = np.concatenate([np.diff(np.asarray(c, dtype=np.float64), axis=0) for c in chunks])
    marginals = np.sort(changes, axis=0)  # (M_pool, C)
    rng = np.random.default_rng(seed)
    first, noise = rng.standard_normal((2, NORTA_DRAWS))
    pairs = [(i, j) for i in range(n) for j in range(i + 1, n)]
    left, right = np.full(len(pairs), -1.0), np.full(len(pairs), 1.0)
    wanted = np.array([target[i, j] for i, j in pairs])
    rows_i, rows_j = [i for i, _ in pairs], [j for _, j in pairs]

    def inverse(u: np.ndarray, channels: list[int]) -> np.ndarray:
        index = np.minimum((u * len(marginals)).astype(np.int64), len(marginals) - 1)
        return marginals[index, np.array(channels)[:, None]]

    x_i = inverse(np.broadcast_to(ndtr(first), (len(pairs), NORTA_DRAWS)), rows_i)
    for _ in range(NORTA_STEPS):
        rho = (left + right) / 2
        z = rho[:, None] * first + np.sqrt(1 - rho[:, None] ** 2) * noise
        made = _pearson(x_i, inverse(ndtr(z), rows_j))
        low = made < wanted  # the correlation passed on grows with rho
        left, right = np.where(low, rho, left), np.where(low, right, rho)
    normal = np.eye(n)
    for (i, j), rho in zip(pairs, (left + right) / 2, strict=True):
        normal[i, j] = normal[j, i] = rho
    return _nearest_correlation(normal)


@dataclass(frozen=True)
class CoupledDraw(CategoricalDraw):
    """ChatEMG's categorical draw from uniforms coupled across the channels of a step:
    ``Phi(z)``, ``z ~ N(0, correlation)`` along the last axis (the module doc)."""

    correlation: torch.Tensor = field(default_factory=lambda: torch.eye(8, dtype=torch.float64))

    def random(
        self, shape: tuple[int, ...], generator: torch.Generator | None, device: torch.device
    ) -> torch.Tensor:
        if shape[-1] != len(self.correlation):
            raise ValueError(
                f"a coupling of {len(self.correlation)} channels cannot draw for {shape[-1]}"
            )
        factor = torch.linalg.cholesky(self.correlation.to(torch.float64))
        z = torch.randn(shape, generator=generator, device=device, dtype=torch.float64)
        u = 0.5 * (1 + torch.erf((z @ factor.T.to(device)) / math.sqrt(2.0)))
        return u.clamp_(max=1 - 1e-12).to(torch.float32)
