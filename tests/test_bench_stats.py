"""Per-subject summaries, the paper's rank-sum test and the paired statistics, on known numbers."""

import math

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from chatemg.stats import (
    EQUIVALENCE_CONFIDENCE,
    SIGNIFICANCE,
    attainable_z,
    can_reject,
    combine,
    equivalence_p,
    hodges_lehmann,
    holm,
    paired_comparison,
    ranksum_greater,
    signed_rank_greater,
    signed_rank_mid_p,
    stouffer,
    summarize_subjects,
)
from chatemg.verdict import decide


def test_subject_means_stds_and_average():
    table = pd.DataFrame(
        {"subject": ["a", "a", "b", "b", "b"], "accuracy": [0.5, 0.7, 0.9, 0.9, 0.6]}
    )
    summary = summarize_subjects(table)
    assert summary.mean == pytest.approx({"a": 0.6, "b": 0.8})
    assert summary.std["a"] == pytest.approx(0.1) and summary.std["b"] == pytest.approx(
        np.std([0.9, 0.9, 0.6])
    )
    assert summary.average == pytest.approx(0.7)  # subjects weigh equally, not recordings
    single = summarize_subjects(pd.DataFrame({"subject": ["c"], "accuracy": [0.4]}))
    assert single.std == {"c": 0.0}
    with pytest.raises(ValueError, match="no per-recording results"):
        summarize_subjects(pd.DataFrame({"subject": [], "accuracy": []}))


def test_ranksum_is_one_sided_greater_by_hand():
    """x = (3, 4) over y = (1, 2): rank sum 7, expected 5, sd sqrt(20/12), so z = 1.5492."""
    z = (7 - 2 * 5 / 2) / math.sqrt(2 * 2 * 5 / 12)
    hand = 0.5 * math.erfc(z / math.sqrt(2))  # 1 - Phi(z) = 0.060668
    assert ranksum_greater(np.array([3.0, 4.0]), np.array([1.0, 2.0])) == pytest.approx(hand)
    assert hand == pytest.approx(0.060668, abs=1e-6)
    assert ranksum_greater(np.array([1.0, 2.0]), np.array([3.0, 4.0])) == pytest.approx(1 - hand)
    with pytest.raises(ValueError, match="needs accuracies on both sides"):
        ranksum_greater(np.array([1.0]), np.array([]))


def test_signed_rank_exact_p_by_hand():
    # |d| ranks 5 2 1 3 4 6, only rank 1 negative: W+ = 20 of 21; sign patterns with W+ >= 20
    # are "all positive" (21) and "only rank 1 negative" (20): 2 of 2**6
    d = np.array([0.05, 0.02, -0.01, 0.03, 0.04, 0.06])
    assert signed_rank_greater(d) == pytest.approx(2 / 64)
    # ties share mid-ranks, zeros drop out: d = +1, +1, -1, 0 -> ranks 2 2 2, W+ = 4 of 6;
    # W+ >= 4 for 4 of the 8 patterns (+++, ++-, +-+, -++)
    assert signed_rank_greater(np.array([1.0, 1.0, -1.0, 0.0])) == pytest.approx(4 / 8)
    assert signed_rank_greater(-d) == pytest.approx(1.0 - 1 / 64)  # W+ >= 1: all but W+ = 0
    assert signed_rank_greater(np.zeros(5)) == 1.0
    with pytest.raises(ValueError, match="finite differences"):
        signed_rank_greater(np.array([0.1, np.nan]))


def test_signed_rank_matches_scipy_exact_and_monte_carlo_beyond():
    rng = np.random.default_rng(3)
    small, large = rng.normal(0.3, 1, 12), rng.normal(0.3, 1, 30)
    exact = stats.wilcoxon(small, alternative="greater", method="exact").pvalue
    assert signed_rank_greater(small) == pytest.approx(exact, abs=1e-12)
    normal = stats.wilcoxon(large, alternative="greater", method="approx").pvalue
    assert signed_rank_greater(large, seed=1) == pytest.approx(normal, abs=0.01)
    assert signed_rank_greater(large, seed=1) == signed_rank_greater(large, seed=1)


def test_holm_by_hand():
    # sorted 0.005, 0.01, 0.03, 0.04 times 4, 3, 2, 1 = 0.02, 0.03, 0.06, 0.04 -> running max
    adjusted = holm(np.array([0.01, 0.04, 0.03, 0.005]))
    np.testing.assert_allclose(adjusted, [0.03, 0.06, 0.06, 0.02])
    np.testing.assert_allclose(holm(np.array([0.5, 0.9])), [1.0, 1.0])  # capped at 1
    assert holm(np.array([])).size == 0


def test_paired_comparison_of_known_accuracies():
    baseline = np.array([0.60, 0.70, 0.80, 0.65, 0.75])
    synthetic = baseline + np.array([0.05, 0.02, 0.04, 0.01, 0.03])
    result = paired_comparison(synthetic, baseline)
    assert result.n_subjects == 5 and result.mean_difference == pytest.approx(0.03)
    assert result.estimate == pytest.approx(0.03)  # symmetric differences: HL = mean = median
    assert result.effect_size == pytest.approx(0.03 / np.std([5, 2, 4, 1, 3], ddof=1) * 100)
    assert result.p_signed_rank == pytest.approx(1 / 32)  # all five positive
    assert result.p_floor == pytest.approx(1 / 32)
    # n = 5: 95 % is out of reach (P(T+ = 0) = 1/32 > 0.025): the widest interval, 15/16
    assert (result.ci_low, result.ci_high) == pytest.approx((0.01, 0.05))
    assert result.ci_level == pytest.approx(1 - 2 / 32)
    with pytest.raises(ValueError, match="two equal non-empty vectors"):
        paired_comparison(synthetic, baseline[:4])


def test_stouffer_by_hand_and_combination():
    # z = 1.6449 (p 0.05) and 0 (p 0.5), weights sqrt(4), sqrt(9):
    # Z = (2 * 1.6449 + 0) / sqrt(4 + 9) = 0.9124 -> p = 0.1808
    assert stouffer(np.array([0.05, 0.5]), np.array([4, 9])) == pytest.approx(0.1808, abs=1e-3)
    a, b = np.array([0.01, 0.03, 0.02]), np.array([0.05, 0.04])
    combined = combine([a, b])
    assert (combined.n_subjects, combined.k) == (5, 2)
    assert combined.mean_difference == pytest.approx(0.03)  # over all five subjects
    assert combined.estimate == pytest.approx(0.03)
    assert combined.ci_low <= 0.03 <= combined.ci_high
    # all positive: mid-p 2**-(n+1) per sample, 1/16 and 1/8, which is also the floor
    mid = stouffer(np.array([1 / 16, 1 / 8]), np.array([3, 2]))
    assert combined.p_stouffer == pytest.approx(mid)
    assert combined.p_floor == pytest.approx(mid)
    assert combined.p_stouffer_less == pytest.approx(1 - mid)
    assert combined.p_two_sided == pytest.approx(2 * mid)
    effects = [a.mean() / a.std(ddof=1), b.mean() / b.std(ddof=1)]
    weights = np.sqrt([3, 2])
    assert combined.effect_size == pytest.approx(np.dot(weights, effects) / weights.sum())
    with pytest.raises(ValueError, match="one n per p-value"):
        stouffer(np.array([0.1]), np.array([3, 4]))
    with pytest.raises(ValueError, match="inside"):
        stouffer(np.array([1.0, 0.5]), np.array([3, 4]))  # an exact p of 1 needs mid-p
    with pytest.raises(ValueError, match="non-empty samples"):
        combine([a, np.array([])])


def test_an_all_negative_table_weighs_in_no_more_than_its_subjects_can():
    """Issue 35: an exact p of 1 clipped at 1 - 1e-12 gave z = -7 for 8 subjects, which can
    give at most |z| = probit(1 - 2**-9) = 2.89, and vetoed every combination."""
    positive = np.array([0.05, 0.02, 0.04, 0.03, 0.06, 0.01, 0.07, 0.08])
    negative = -positive
    assert signed_rank_mid_p(negative) == pytest.approx(1 - 2**-9)
    assert signed_rank_mid_p(positive) == pytest.approx(2**-9)
    assert signed_rank_mid_p(np.zeros(4)) == 0.5  # no evidence either way: z = 0
    for sample in (positive, negative):
        assert abs(stats.norm.isf(signed_rank_mid_p(sample))) == pytest.approx(attainable_z(8))
    assert attainable_z(8) == pytest.approx(2.89, abs=0.01)
    # two tables pointing opposite ways, equally sized: they cancel, neither vetoes
    both = combine([positive, negative])
    assert both.z_stouffer == pytest.approx(0.0, abs=1e-12)
    assert both.p_two_sided == pytest.approx(1.0)
    # a clear shift in one table and an all-negative other: |z| within what 16 subjects allow
    rng = np.random.default_rng(0)
    for _ in range(50):
        samples = [rng.normal(rng.normal(0, 0.03), 0.03, 8) for _ in range(3)]
        c = combine(samples)
        assert abs(c.z_stouffer) <= c.z_floor + 1e-12
        assert c.p_floor <= min(c.p_stouffer, c.p_stouffer_less) + 1e-12


def test_mid_p_directions_add_to_one_and_match_the_exact_p():
    rng = np.random.default_rng(5)
    for n in (3, 6, 9):
        d = np.round(rng.normal(0.01, 0.03, n), 2)  # rounded: ties and zeros
        exact = signed_rank_greater(d)
        mid = signed_rank_mid_p(d)
        assert mid + signed_rank_mid_p(-d) == pytest.approx(1.0)
        if np.any(d != 0):
            assert mid <= exact  # mid-p takes half the observed statistic's mass off


def test_signed_rank_on_tied_data_matches_scipy_permutation():
    """Ties share mid-ranks and zeros drop out: scipy's own permutation test over the same
    statistic (every sign flip of the nonzero differences) gives the same exact p."""

    def w_plus(x, axis=-1):
        ranks = stats.rankdata(np.abs(x), axis=axis)
        return np.sum(ranks * (x > 0), axis=axis)

    def exact(x):
        return stats.permutation_test(
            (x,), w_plus, permutation_type="samples", alternative="greater", n_resamples=np.inf
        ).pvalue

    for d in (
        np.array([0.02, 0.02, -0.01, 0.03, 0.02, -0.02, 0.01, 0.04]),
        np.array([0.01, -0.01, 0.01, 0.0, 0.02, 0.02, -0.03]),
    ):
        nonzero = d[d != 0]
        assert signed_rank_greater(d) == pytest.approx(exact(nonzero), abs=1e-12)
        assert signed_rank_greater(-d) == pytest.approx(exact(-nonzero), abs=1e-12)
        method = stats.PermutationMethod(n_resamples=np.inf)
        scipy_p = stats.wilcoxon(nonzero, alternative="greater", method=method).pvalue
        assert signed_rank_greater(d) == pytest.approx(scipy_p, abs=1e-12)


def test_equivalence_rejects_exactly_when_the_90_percent_interval_is_inside_the_margin():
    rng = np.random.default_rng(7)
    for _ in range(200):
        d = rng.normal(rng.normal(0, 0.02), 0.015, 8)
        margin = 0.02
        _, low, high, _ = hodges_lehmann(d, EQUIVALENCE_CONFIDENCE)
        inside = -margin < low and high < margin
        assert (equivalence_p(d, margin) < SIGNIFICANCE) == inside, d


def test_a_comparison_tests_both_ways_and_for_equivalence():
    baseline = np.linspace(0.6, 0.8, 8)
    hurt = paired_comparison(baseline - np.linspace(0.03, 0.06, 8), baseline)
    assert hurt.p_signed_rank == pytest.approx(1.0)
    assert hurt.p_signed_rank_less == pytest.approx(1 / 256)
    assert hurt.p_two_sided == pytest.approx(2 / 256)
    assert decide(hurt.p_two_sided, hurt.p_signed_rank, hurt.p_signed_rank_less, 1.0) == "hurts"
    # symmetric (issue 47): where either test cannot reject, neither verdict is read
    assert decide(hurt.p_two_sided, 1.0, 1 / 256, None) == "not testable"
    assert decide(None, 0.5, 0.5, 1 / 256) == "not testable"
    same = paired_comparison(baseline + np.linspace(-0.005, 0.006, 8), baseline)
    assert same.p_equivalence == pytest.approx(1 / 256)  # every difference inside +-2 points
    assert same.equivalence_low > -0.02 and same.equivalence_high < 0.02
    verdict = decide(same.p_two_sided, same.p_signed_rank, same.p_signed_rank_less,
                     same.p_equivalence)  # fmt: skip
    assert verdict == "equivalent"
    helped = paired_comparison(baseline + 0.05, baseline)
    assert decide(helped.p_two_sided, helped.p_signed_rank, helped.p_signed_rank_less, 1.0) == (
        "helps"
    )
    assert decide(None, 0.5, 0.5, None) == "not testable"
    assert decide(0.3, 0.15, 0.85, 0.4) == "inconclusive"
    assert can_reject(8, 6, sides=2) and not can_reject(8, 7, sides=2)  # 7 x 2/256 > 0.05
