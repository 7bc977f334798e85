"""The subject as the unit: pseudo-replication, attainable p-values, Hodges-Lehmann intervals,
and the meta-analysis's refusal to count a recording twice (issue 25)."""

from itertools import product
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

from chatemg.report.combined import independent_tables
from chatemg.stats import (
    can_reject,
    hodges_lehmann,
    pair_by_subject,
    paired_comparison,
    signed_rank_greater,
    smallest_holm,
    smallest_signed_rank_p,
    walsh_averages,
)


def per_recording(values: dict[str, list[float]]) -> pd.Series:
    """Accuracies indexed by (subject, recording), as a table row holds them."""
    index = [(s, f"{s}/r{i}") for s, v in values.items() for i in range(len(v))]
    names = ["subject", "recording"]
    return pd.Series(
        [a for v in values.values() for a in v], pd.MultiIndex.from_tuples(index, names=names)
    )


def test_duplicated_recordings_of_one_subject_reject_only_at_the_recording_level():
    # six subjects; one (A) recorded 20 times with the same large gain, the others split
    gains = {"A": [0.2] * 20, "B": [-0.05], "C": [0.03], "D": [-0.04], "E": [0.02], "F": [-0.01]}
    baseline = {s: [0.6] * len(v) for s, v in gains.items()}
    synthetic = {s: [0.6 + g for g in v] for s, v in gains.items()}
    recordings = np.concatenate([v for v in gains.values()])
    assert signed_rank_greater(recordings) < 0.001  # 25 "independent" recordings: rejects
    pairs = pair_by_subject(per_recording(synthetic), per_recording(baseline))
    assert pairs.subjects == ("A", "B", "C", "D", "E", "F") and len(pairs.recordings) == 25
    result = paired_comparison(pairs.synthetic, pairs.baseline)
    assert result.n_subjects == 6
    assert result.p_signed_rank > 0.2  # six subjects, three of them worse: no evidence
    np.testing.assert_allclose(
        pairs.synthetic - pairs.baseline, [0.2, -0.05, 0.03, -0.04, 0.02, -0.01]
    )


@pytest.mark.parametrize(("n", "floor"), [(6, 1 / 64), (16, 1 / 65536)])
def test_the_smallest_attainable_p_is_one_sign_pattern_in_two_to_the_n(n, floor):
    assert smallest_signed_rank_p(n) == pytest.approx(floor)
    assert signed_rank_greater(np.arange(1, n + 1) / 100) == pytest.approx(floor)  # all positive


def test_a_holm_family_too_large_for_its_subjects_cannot_reject():
    assert smallest_holm(6, 52) == pytest.approx(52 / 64)  # the ablation of issue 25
    assert not can_reject(6, 52) and not can_reject(3)  # 1/8 >= 0.05 even for one test
    assert smallest_holm(8, 12) == pytest.approx(12 / 256) and can_reject(8, 12)
    assert not can_reject(8, 13)  # 13/256 = 0.051
    assert smallest_holm(2, 5) == 1.0  # capped
    with pytest.raises(ValueError, match=">= 0"):
        smallest_signed_rank_p(-1)


def brute_force_interval(d: np.ndarray, confidence: float = 0.95) -> tuple[float, float, float]:
    """The exact interval from all 2**n sign patterns of the ranks and all Walsh averages."""
    n = d.size
    statistics = np.array([sum(r for r, s in zip(range(1, n + 1), signs, strict=True) if s)
                           for signs in product((0, 1), repeat=n)])  # fmt: skip
    walsh = sorted((d[i] + d[j]) / 2 for i in range(n) for j in range(i, n))
    k = max(1, sum(np.mean(statistics <= t) <= (1 - confidence) / 2 for t in range(len(walsh))))
    level = 1 - 2 * np.mean(statistics <= k - 1)
    return walsh[k - 1], walsh[len(walsh) - k], level


def test_hodges_lehmann_and_its_exact_interval_match_brute_force():
    rng = np.random.default_rng(7)
    for n in (3, 6, 8, 11):
        d = rng.normal(0.02, 0.05, n)
        estimate, low, high, level = hodges_lehmann(d)
        walsh = walsh_averages(d)
        assert walsh.size == n * (n + 1) // 2
        assert estimate == pytest.approx(np.median(walsh))
        assert (low, high, level) == pytest.approx(brute_force_interval(d))
        assert low <= estimate <= high
    # n = 8: the tabled critical value T+ <= 3 (P 5/256), so Walsh averages 4 and 33 of 36
    estimate, low, high, level = hodges_lehmann(np.arange(1.0, 9.0))
    assert (estimate, low, high) == (4.5, 2.0, 7.0) and level == pytest.approx(1 - 10 / 256)


def test_symmetric_differences_centre_the_estimate_and_its_interval():
    d = 0.1 + np.array([-0.3, -0.1, -0.05, 0.0, 0.05, 0.1, 0.3])
    estimate, low, high, _ = hodges_lehmann(d)
    assert estimate == pytest.approx(0.1)
    assert 0.1 - low == pytest.approx(high - 0.1)


def test_the_meta_analysis_refuses_tables_that_share_recordings():
    condition = SimpleNamespace(recordings=frozenset({"myo/s1/r0", "myo/s1/r1", "myo/s2/r0"}))
    subject = SimpleNamespace(recordings=frozenset({"myo/s1/r1", "myo/s2/r0"}))
    session = SimpleNamespace(recordings=frozenset({"ciil/s1/r0"}))
    found = {"condition/myo": condition, "subject/myo": subject, "session/ciil": session}
    kept, left_out = independent_tables(found)
    assert kept == ["condition/myo", "session/ciil"]
    assert left_out == {"subject/myo": "shares 2 recordings with condition/myo"}
