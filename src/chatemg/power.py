"""What a comparison over subjects can decide: its attainable floors and its power.

A family of signed-rank tests over n subjects has a floor: the smallest Holm-adjusted p it can
reach whatever the data (:func:`chatemg.stats.smallest_holm`). A row whose floor lies at or
above the level can never be decided, and a verdict rule that lets such a row read
"equivalent" where "hurts" was out of reach leans every tally toward "no difference"; so a
decision row states both floors (:func:`floors`) and is testable only where both lie below the
level (docs/method.md section 11).

A testable row can still be too small for its effect. ``mde_80`` is the smallest shift the
row's test detects with 80 % power at the first Holm step's level (``SIGNIFICANCE / members``,
where the smallest p of a family must land for anything to be rejected): subjects are drawn
with replacement from the row's observed per-subject differences, re-centred on a candidate
shift, and each draw is tested against the exact signed-rank null of its size (the untied
distribution's critical values: a draw's ties are rare and move a critical value by at most
half a rank). The same draws serve every candidate (common random numbers), so power rises
with the shift in every draw and a bisection finds the smallest shift. A pooled row over
independent samples is tested the way :func:`chatemg.stats.combine` tests it, by Stouffer's Z
of each sample's mid-p, each sample drawn from its own differences.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import stats

from chatemg.stats import SIGNIFICANCE, signed_rank_null, smallest_holm, stouffer_z

#: The power a detectable shift must reach.
POWER = 0.8
#: Draws of subjects per candidate shift, and the precision of the shift (accuracy units).
DRAWS = 2000
PRECISION = 1e-4


@dataclass(frozen=True)
class Floors:
    """The smallest Holm-adjusted values a row's two tests can reach in its family."""

    directional: float  # helps / hurts: the two-sided signed-rank test
    equivalence: float  # the paired equivalence test (two one-sided tests)

    @property
    def testable(self) -> bool:
        """Both a directional verdict and equivalence are reachable."""
        return self.directional < SIGNIFICANCE and self.equivalence < SIGNIFICANCE


def floors(sizes: list[int], members: int) -> Floors:
    """The floors of a row over independent samples of ``sizes`` subjects (one sample: a
    table's row) in a Holm family of ``members``: the two-sided test's smallest p is twice
    the one-sided one (one sample: 2**-n; several: the Stouffer Z of their most extreme
    mid-p values, as :func:`chatemg.stats.combine` bounds it), the equivalence test's is
    one-sided over every subject at once."""
    if not sizes or min(sizes) < 1 or members < 1:
        raise ValueError(f"floors need samples of >= 1 subject and >= 1 member, got {sizes}")
    if len(sizes) == 1:
        directional = smallest_holm(sizes[0], members, sides=2)
    else:
        n = np.asarray(sizes, dtype=float)
        extreme = float(stats.norm.sf(stouffer_z(2.0 ** -(n + 1), n)))
        directional = min(1.0, members * 2 * extreme)
    return Floors(directional, smallest_holm(sum(sizes), members))


def mde_80(samples: list[np.ndarray], members: int, direction: float, seed: int = 0) -> float:
    """The smallest shift (accuracy units, >= 0) in the sign of ``direction`` that the row's
    test over ``samples`` (per-subject differences; several: a pooled row) rejects with
    :data:`POWER` at ``SIGNIFICANCE / members`` (see module doc); inf if none does below
    the differences' range times 10."""
    sign = -1.0 if direction < 0 else 1.0
    rng = np.random.default_rng(seed)
    centred = [np.asarray(d, float) - np.median(np.asarray(d, float)) for d in samples]
    draws = [c[rng.integers(0, c.size, size=(DRAWS, c.size))] for c in centred]
    level = SIGNIFICANCE / members
    spread = max(float(np.ptp(np.concatenate(centred))), PRECISION)
    low, high = 0.0, 10 * spread
    if _power(draws, sign * high, level) < POWER:
        return float("inf")
    while high - low > PRECISION:
        middle = (low + high) / 2
        low, high = (middle, high) if _power(draws, sign * middle, level) < POWER else (low, middle)
    return high


def _power(draws: list[np.ndarray], shift: float, level: float) -> float:
    """The share of draws (each sample's rows shifted by ``shift``) whose two-sided test
    rejects at ``level``: one sample's exact signed-rank test, or several samples' Stouffer Z."""
    shifted = [d + shift for d in draws]
    if len(shifted) == 1:
        p_greater, p_less = _exact_p(shifted[0]), _exact_p(-shifted[0])
    else:
        sizes = np.array([d.shape[1] for d in shifted], dtype=float)
        z = sum(np.sqrt(n) * _z(d) for n, d in zip(sizes, shifted, strict=True))
        z = z / np.sqrt(sizes.sum())
        p_greater, p_less = stats.norm.sf(z), stats.norm.cdf(z)
    return float(np.mean(2 * np.minimum(p_greater, p_less) < level))


def _statistic(d: np.ndarray) -> np.ndarray:
    """T+ of each row of ``d``: the rank sum of its positive differences (ranks of |d|)."""
    ranks = stats.rankdata(np.abs(d), axis=1)
    return np.sum(np.where(d > 0, ranks, 0.0), axis=1)


def _exact_p(d: np.ndarray) -> np.ndarray:
    """One-sided (> 0) signed-rank p of each row, from the exact untied null of its size."""
    n = d.shape[1]
    upper = np.cumsum(signed_rank_null(n)[::-1])[::-1]  # P(T+ >= t), t = 0..n(n+1)/2
    t = np.clip(np.ceil(_statistic(d) - 1e-9).astype(int), 0, upper.size - 1)
    return upper[t]


def _z(d: np.ndarray) -> np.ndarray:
    """Each row's probit of its one-sided mid-p (> 0), as :func:`chatemg.stats.combine` takes
    it from each sample: from the exact untied null of the row's size, for all draws at once
    (:func:`chatemg.stats.signed_rank_mid_p` is one sample's, with ties, too slow for 2000)."""
    n = d.shape[1]
    null = signed_rank_null(n)
    above = np.cumsum(null[::-1])[::-1] - null  # P(T+ > t)
    t = _statistic(d)
    at = np.clip(np.floor(t + 1e-9).astype(int), 0, null.size - 1)
    mid = above[at] + null[at] / 2
    return stats.norm.isf(np.clip(mid, 1e-300, 1 - 1e-16))
