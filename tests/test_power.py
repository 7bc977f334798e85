"""A decision row's floors and its power (chatemg.power): what a family can decide at its n."""

import numpy as np
import pytest

from chatemg import stats
from chatemg.power import floors, mde_80


def test_the_floors_of_a_table_row_and_of_a_pooled_row():
    """Issue 47: 9 members over 8 subjects floor at 9 x 2 / 2**8 = 0.07 (helps and hurts out
    of reach) while equivalence floors at 0.035; at 18 and 21 subjects both are far below."""
    small = floors([8], 9)
    assert small.directional == pytest.approx(9 * 2 / 2**8)
    assert small.equivalence == pytest.approx(9 / 2**8)
    assert not small.testable  # one verdict reachable is not enough
    assert floors([18], 9).testable and floors([21], 9).directional == pytest.approx(18 / 2**21)
    pooled = floors([18, 21], 9)
    assert pooled.testable and pooled.directional < floors([21], 9).directional
    assert pooled.equivalence == pytest.approx(9 / 2**39)


def _realised_power(differences: np.ndarray, shift: float, members: int, draws: int = 600):
    """The power of the report's own test (stats.signed_rank_greater, exact), measured by
    drawing subjects from ``differences`` re-centred on ``shift``."""
    rng = np.random.default_rng(7)
    centred = differences - np.median(differences)
    hits = 0
    for _ in range(draws):
        d = centred[rng.integers(0, centred.size, centred.size)] + shift
        p = stats.two_sided(stats.signed_rank_greater(d), stats.signed_rank_greater(-d))
        hits += p < stats.SIGNIFICANCE / members
    return hits / draws


def test_mde_80_is_the_shift_the_exact_test_detects_four_times_in_five():
    rng = np.random.default_rng(0)
    d = rng.normal(-0.04, 0.07, 18)
    mde = mde_80([d], members=9, direction=-1.0)
    assert 0.03 < mde < 0.09  # about (2.8 + 0.84) x 0.07 / sqrt(18)
    assert 0.72 <= _realised_power(d, -mde, 9) <= 0.92
    assert _realised_power(d, -0.6 * mde, 9) < 0.6
    # more members, a stricter level, a larger shift; pooling more subjects, a smaller one
    assert mde_80([d], members=30, direction=-1.0) > mde
    assert mde_80([d, rng.normal(-0.04, 0.07, 21)], members=9, direction=-1.0) < mde


def test_the_exact_null_matches_enumerating_every_sign_pattern_ties_included():
    rng = np.random.default_rng(3)
    for _ in range(50):
        d = np.round(rng.normal(0.01, 0.03, rng.integers(2, 12)), 2)
        if not d.any():
            continue
        nonzero = d[d != 0]
        ranks = stats.stats.rankdata(np.abs(nonzero))
        flips = (np.arange(2**ranks.size)[:, None] >> np.arange(ranks.size)) & 1
        totals = flips @ ranks
        observed = ranks[nonzero > 0].sum()
        assert stats.signed_rank_greater(d) == np.mean(totals >= observed - 1e-9)
