"""Statistics over per-recording accuracies (docs/method.md section 8), as pure functions.

Accuracy is scored per intent-inferral recording; a subject's cell is the mean +- std over its
recordings, a method's average is the mean over subjects, and the paper compares the synthetic
method with each baseline by a one-sided Wilcoxon rank-sum test over all recordings pooled
(``scipy.stats.ranksums``, alternative "greater": is the synthetic method's distribution
shifted up?) - kept for comparison with its tables, never for a decision: it treats every
recording as independent. The benchmark's own comparisons are paired and over subjects (below).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy import stats


@dataclass(frozen=True)
class SubjectSummary:
    """Per-subject mean and std of accuracy, and their average over subjects."""

    mean: dict[str, float]
    std: dict[str, float]
    average: float


def summarize_subjects(results: pd.DataFrame) -> SubjectSummary:
    """From a table with ``subject`` and ``accuracy`` columns (one row per recording).

    A subject with one recording has std 0 (population std, ``ddof=0``), not NaN, so a table
    cell is always printable; the average weights every subject equally, as the paper's.
    """
    if results.empty:
        raise ValueError("no per-recording results to summarise")
    grouped = results.groupby("subject", sort=False)["accuracy"]
    mean = {str(k): float(v) for k, v in grouped.mean().items()}
    std = {str(k): float(v) for k, v in grouped.std(ddof=0).items()}
    return SubjectSummary(mean, std, float(np.mean(list(mean.values()))))


def ranksum_greater(synthetic: np.ndarray, baseline: np.ndarray) -> float:
    """One-sided Wilcoxon rank-sum p-value that ``synthetic`` accuracies exceed ``baseline``'s."""
    synthetic, baseline = np.asarray(synthetic, float), np.asarray(baseline, float)
    if synthetic.size == 0 or baseline.size == 0:
        raise ValueError("the rank-sum test needs accuracies on both sides")
    return float(stats.ranksums(synthetic, baseline, alternative="greater").pvalue)


# ---- paired comparisons over subjects (MOABB's meta-analysis, with the subject as the unit) ---
#
# Every method of a table is scored on the same recordings, but a subject's recordings are not
# independent of each other (same arm, same electrodes, same day): treating 16 recordings of 8
# subjects as 16 samples is pseudo-replication. So a comparison first pairs the recordings both
# methods were scored on, averages each subject's paired differences (synthetic minus
# baseline), and tests and estimates over those per-subject differences only: the one-sided
# Wilcoxon signed-rank test by exact sign flipping (to EXACT_MAX subjects, seeded Monte Carlo
# above), the Hodges-Lehmann estimate (median of the Walsh averages) with its exact
# signed-rank confidence interval (distribution-free: it assumes only differences symmetric
# about the shift, and keeps its coverage at n = 6-16 where a percentile bootstrap of the mean
# under-covers), and d_z = mean / std of the differences. Each comparison is tested both ways
# and for equivalence: the one-sided p that it helps (> 0) and that it hurts (< 0), the
# two-sided p = 2 min of the two that a decision reads (one family for both directions, so
# the chance of any false "helps" or "hurts" in a family stays at the level), and the paired
# equivalence test at a margin m (two one-sided signed-rank tests that the shift lies above -m
# and below +m; both reject at 5 % exactly when the exact 90 % interval lies inside [-m, +m]).
# A test is only worth running where it can reject: with n subjects the smallest one-sided
# signed-rank p is 1 / 2**n (two-sided 2 / 2**n), so a Holm family of m comparisons can never
# go below m / 2**n (:func:`smallest_holm`). Comparisons are combined over tables by Stouffer's
# weighted Z (weights sqrt(subjects)) of the tables' mid-p values, only over tables whose
# recordings are disjoint (the caller checks; see chatemg.report.combined).

#: The signed-rank test's null distribution is exact up to EXACT_MAX nonzero differences (every
#: sign pattern, counted by dynamic programming over the ranks), else from N_FLIPS seeded flips.
EXACT_MAX = 400
N_FLIPS = 2**16
CONFIDENCE = 0.95
#: The level every test of a report is read at (Holm-adjusted in a primary family).
SIGNIFICANCE = 0.05
#: The interval the equivalence test inverts: both one-sided tests at SIGNIFICANCE.
EQUIVALENCE_CONFIDENCE = 1 - 2 * SIGNIFICANCE
#: The smallest accuracy difference that matters (0..1): 2 points, the default of a report's
#: ``margin`` (a config value; every report prints the one it used).
MARGIN = 0.02
#: Seed of every bootstrap interval and Monte Carlo signed-rank test of a report.
STATS_SEED = 0
#: Accuracy differences (0..1) whose std is below this are all equal.
SPREAD_TOLERANCE = 1e-12
#: Named in every comparison of report.json; reports/README.md says the rest (at n <= 5
#: subjects 95 % is unattainable and the interval is the widest one, its coverage in ci_level).
INTERVAL_METHOD = "Hodges-Lehmann, exact signed-rank 95 % interval (coverage: ci_level)"


@dataclass(frozen=True)
class PairedComparison:
    """A method against a baseline over the subjects both were scored on."""

    n_subjects: int
    estimate: float  # Hodges-Lehmann shift, synthetic - baseline, accuracy units (0..1)
    ci_low: float  # exact signed-rank interval of the shift
    ci_high: float
    ci_level: float  # its exact coverage (>= CONFIDENCE where n allows)
    mean_difference: float  # mean over subjects
    effect_size: float  # d_z: mean / std (ddof 1) over subjects; NaN when undefined
    p_signed_rank: float  # one-sided: the subjects' differences are shifted above 0
    p_floor: float  # the smallest p the test can give at n_subjects
    p_signed_rank_less: float = float("nan")  # one-sided: shifted below 0 (it hurts)
    p_two_sided: float = float("nan")  # 2 x the smaller one-sided p, capped at 1
    margin: float = MARGIN
    p_equivalence: float = float("nan")  # the larger p of the two one-sided tests at +-margin
    equivalence_low: float = float("nan")  # the exact EQUIVALENCE_CONFIDENCE interval
    equivalence_high: float = float("nan")
    interval_method: str = INTERVAL_METHOD


def smallest_signed_rank_p(n: int) -> float:
    """The smallest one-sided signed-rank p-value ``n`` paired differences can give: all
    positive, one sign pattern of 2**n."""
    if n < 0:
        raise ValueError(f"a number of differences is >= 0, got {n}")
    return 2.0**-n


def smallest_holm(n: int, m: int, sides: int = 1) -> float:
    """The smallest Holm-adjusted value a family of ``m`` signed-rank tests over ``n``
    subjects can reach (its smallest p - ``sides`` / 2**n - times m, capped at 1): at or above
    the significance level, the family cannot reject whatever the data, so it should not be
    run as a test."""
    return min(1.0, m * sides * smallest_signed_rank_p(n))


def can_reject(n: int, m: int = 1, sides: int = 1) -> bool:
    """Whether a Holm family of ``m`` signed-rank tests over ``n`` subjects can reject at all."""
    return smallest_holm(n, m, sides) < SIGNIFICANCE


def combined_can_reject(p_floors: list[float], m: int = 1) -> bool:
    """Whether a Holm family of ``m`` Stouffer combinations can reject two-sided: the
    smallest floor of its members (what their samples' sizes allow) times m, doubled, below
    the level."""
    return 2 * (m * min(p_floors)) < SIGNIFICANCE


def holm_where_testable(
    p_two_sided: list[float], p_equivalence: list[float], tested: bool, equivalence_tested: bool
) -> list[tuple[float | None, float | None]]:
    """Holm over one family, each test on its own: every member's adjusted (two-sided,
    equivalence) p-values, None for a test the family cannot reject at its n (not run)."""
    adjusted = holm(np.array(p_two_sided))
    adjusted_equivalence = holm(np.array(p_equivalence))
    return [
        (float(p) if tested else None, float(e) if equivalence_tested else None)
        for p, e in zip(adjusted, adjusted_equivalence, strict=True)
    ]


def _signed_ranks(differences: np.ndarray) -> tuple[np.ndarray, float] | None:
    """The nonzero differences' ranks of |d| (ties share mid-ranks) and the statistic T+, the
    positive ones' rank sum; None when no difference is nonzero (Wilcoxon's zeros dropped)."""
    d = np.asarray(differences, dtype=float)
    if d.size == 0 or not np.isfinite(d).all():
        raise ValueError(f"the signed-rank test needs finite differences, got {d.tolist()}")
    d = d[d != 0]
    if d.size == 0:
        return None
    ranks = stats.rankdata(np.abs(d))
    return ranks, float(ranks[d > 0].sum())


def _null_of(ranks: np.ndarray) -> np.ndarray:
    """P(2 T+ = v), v = 0..2 sum(ranks), over every one of the 2**n sign patterns of ``ranks``
    (mid-ranks of ties are halves, so doubled they are integers): each rank's sign is a fair
    coin, added one rank at a time. Exact in floating point to n = 52 (sums of multiples of
    2**-n), and equal there to enumerating the patterns."""
    doubled = np.rint(2 * np.asarray(ranks, dtype=float)).astype(int)
    dist = np.zeros(int(doubled.sum()) + 1)
    dist[0] = 1.0
    for r in doubled:
        shifted = np.zeros_like(dist)
        shifted[r:] = dist[: dist.size - r]
        dist = (dist + shifted) / 2
    return dist


def signed_rank_greater(differences: np.ndarray, seed: int = 0) -> float:
    """One-sided Wilcoxon signed-rank p-value that ``differences`` lie above zero.

    Zero differences are dropped (Wilcoxon's convention), ties share mid-ranks, and the null
    distribution is that of the statistic under every sign flip of the ranks: exact
    for up to ``EXACT_MAX`` nonzero differences (for untied data the same as
    ``scipy.stats.wilcoxon(method="exact")``), else from ``N_FLIPS`` seeded random flips (the
    p-value then counts the observed statistic, so it is never 0). No nonzero difference
    means no evidence either way: p = 1.
    """
    ranked = _signed_ranks(differences)
    if ranked is None:
        return 1.0
    ranks, observed = ranked
    if ranks.size <= EXACT_MAX:  # every one of the 2**n sign patterns
        return float(_null_of(ranks)[int(np.rint(2 * observed)) :].sum())
    signs = np.random.default_rng(seed).random((N_FLIPS, ranks.size)) < 0.5
    return float((1 + np.sum(signs @ ranks >= observed - 1e-9)) / (1 + N_FLIPS))


def signed_rank_mid_p(differences: np.ndarray) -> float:
    """The one-sided (> 0) signed-rank mid-p value: P(T+ > t) + P(T+ = t) / 2 under the exact
    null (up to ``EXACT_MAX`` nonzero differences; above, the normal approximation, which is
    mid-p already).

    What Stouffer combines: unlike the exact p it is never 0 or 1 (all n differences positive
    give 2**-(n+1), all negative 1 - 2**-(n+1), none nonzero 1/2), and the two directions' mid-p
    values add to 1, so a table's probit z is symmetric and bounded by what its subjects can
    attain (:func:`attainable_z`) instead of clipped at an arbitrary floor.
    """
    ranked = _signed_ranks(differences)
    if ranked is None:
        return 0.5
    ranks, observed = ranked
    if ranks.size > EXACT_MAX:
        mean, var = ranks.sum() / 2, np.sum(ranks**2) / 4
        return float(stats.norm.sf((observed - mean) / np.sqrt(var)))
    dist, at = _null_of(ranks), int(np.rint(2 * observed))
    return float(dist[at + 1 :].sum() + dist[at] / 2)


def attainable_z(n: int) -> float:
    """The largest Stouffer z one sample of ``n`` subjects can contribute: the probit of the
    most extreme mid-p, 2**-(n+1) (8 subjects: 2.89)."""
    return float(stats.norm.isf(2.0 ** -(n + 1)))


def equivalence_p(differences: np.ndarray, margin: float, seed: int = 0) -> float:
    """The paired equivalence test at ``margin`` (two one-sided signed-rank tests): the larger
    p of "the shift lies above -margin" and "below +margin". Below the level exactly where the
    exact ``EQUIVALENCE_CONFIDENCE`` signed-rank interval lies inside [-margin, +margin]."""
    if margin <= 0:
        raise ValueError(f"an equivalence margin is > 0, got {margin}")
    d = np.asarray(differences, dtype=float)
    return max(signed_rank_greater(d + margin, seed), signed_rank_greater(margin - d, seed))


def two_sided(p_greater: float, p_less: float) -> float:
    """The two-sided p of a pair of one-sided ones: twice the smaller, capped at 1."""
    return min(1.0, 2 * min(p_greater, p_less))


def walsh_averages(differences: np.ndarray) -> np.ndarray:
    """The n(n+1)/2 pairwise means ``(d_i + d_j) / 2``, i <= j, sorted."""
    d = np.asarray(differences, dtype=float)
    i, j = np.triu_indices(d.size)
    return np.sort((d[i] + d[j]) / 2)


def signed_rank_null(n: int) -> np.ndarray:
    """P(T+ = t), t = 0..n(n+1)/2, of the signed-rank statistic of ``n`` untied differences
    under the null (each sign a fair coin): the exact distribution the interval inverts."""
    dist = np.ones(1)
    for rank in range(1, n + 1):
        dist = np.concatenate([dist, np.zeros(rank)]) + np.concatenate([np.zeros(rank), dist])
        dist /= 2
    return dist


def hodges_lehmann(
    differences: np.ndarray, confidence: float = CONFIDENCE
) -> tuple[float, float, float, float]:
    """Hodges-Lehmann shift of paired differences with its exact signed-rank interval.

    The interval is the Walsh averages between order statistics k and M + 1 - k (M of them),
    k the largest with P(T+ <= k - 1) <= (1 - confidence) / 2: the shifts the two-sided
    signed-rank test would not reject (Hollander & Wolfe). Where even k = 1 exceeds that
    (n <= 5 at 95 %) it is the widest interval, [min, max]. Returns (estimate, low, high,
    coverage), the coverage exact: 1 - 2 P(T+ <= k - 1).
    """
    walsh = walsh_averages(differences)
    if walsh.size == 0:
        raise ValueError("the Hodges-Lehmann estimate needs at least one difference")
    below = np.cumsum(signed_rank_null(np.asarray(differences).size))  # P(T+ <= t)
    k = max(1, int(np.sum(below <= (1 - confidence) / 2 + 1e-12)))
    return (
        float(np.median(walsh)),
        float(walsh[k - 1]),
        float(walsh[walsh.size - k]),
        float(1 - 2 * below[k - 1]),
    )


def standardised_effect(differences: np.ndarray) -> float:
    """Mean over standard deviation (ddof 1) of paired differences; NaN when it is undefined
    (one difference, or all equal: a spread at rounding level, as averaging per subject
    leaves, counts as none rather than as an effect of 1e14)."""
    d = np.asarray(differences, dtype=float)
    spread = d.std(ddof=1) if d.size > 1 else 0.0
    return float(d.mean() / spread) if spread > SPREAD_TOLERANCE else float("nan")


@dataclass(frozen=True)
class SubjectPairs:
    """Two methods' accuracies paired by recording, then averaged per subject."""

    subjects: tuple[str, ...]
    synthetic: np.ndarray  # per subject: mean over its paired recordings
    baseline: np.ndarray
    recordings: pd.Index  # the paired recordings (the index entries both methods have)


def pair_by_subject(synthetic: pd.Series, baseline: pd.Series) -> SubjectPairs:
    """Pair two per-recording accuracy series on their index (which has a ``subject`` level)
    and average each subject's paired recordings: the subject, not the recording, is the unit
    every test and interval is computed over."""
    both = pd.concat([synthetic.rename("s"), baseline.rename("b")], axis=1, join="inner")
    both = both.dropna()
    means = both.groupby(level="subject", sort=True).mean()
    return SubjectPairs(
        tuple(str(s) for s in means.index),
        means["s"].to_numpy(float),
        means["b"].to_numpy(float),
        both.index,
    )


def paired_comparison(
    synthetic: np.ndarray, baseline: np.ndarray, seed: int = 0, margin: float = MARGIN
) -> PairedComparison:
    """The comparison of paired per-subject accuracies (same subjects, same order): both
    one-sided tests, the two-sided p, and the equivalence test at ``margin``."""
    synthetic, baseline = np.asarray(synthetic, float), np.asarray(baseline, float)
    if synthetic.shape != baseline.shape or synthetic.size == 0:
        raise ValueError(
            f"paired accuracies must be two equal non-empty vectors, got {synthetic.shape}"
            f" and {baseline.shape}"
        )
    d = synthetic - baseline
    estimate, low, high, level = hodges_lehmann(d)
    greater, less = signed_rank_greater(d, seed), signed_rank_greater(-d, seed)
    return PairedComparison(
        n_subjects=int(d.size),
        estimate=estimate,
        ci_low=low,
        ci_high=high,
        ci_level=level,
        mean_difference=float(d.mean()),
        effect_size=standardised_effect(d),
        p_signed_rank=greater,
        p_floor=smallest_signed_rank_p(int(d.size)),
        p_signed_rank_less=less,
        p_two_sided=two_sided(greater, less),
        **_equivalence(d, margin, seed),
    )


def _equivalence(d: np.ndarray, margin: float, seed: int) -> dict[str, float]:
    """The equivalence fields of a comparison: the margin, the test's p and the exact
    EQUIVALENCE_CONFIDENCE interval it inverts."""
    _, low, high, _ = hodges_lehmann(d, EQUIVALENCE_CONFIDENCE)
    return {
        "margin": margin,
        "p_equivalence": equivalence_p(d, margin, seed),
        "equivalence_low": low,
        "equivalence_high": high,
    }


def holm(p_values: np.ndarray) -> np.ndarray:
    """Holm's step-down adjusted p-values (same order as given), controlling the
    family-wise error over the comparisons of one family."""
    p = np.asarray(p_values, dtype=float)
    if p.size == 0:
        return p
    order = np.argsort(p, kind="stable")
    scaled = p[order] * (p.size - np.arange(p.size))
    adjusted = np.empty_like(p)
    adjusted[order] = np.minimum(np.maximum.accumulate(scaled), 1.0)
    return adjusted


def stouffer_z(p_values: np.ndarray, n: np.ndarray) -> float:
    """One-sided p-values of independent samples combined by Stouffer's weighted Z, weights
    ``sqrt(n)`` (``n`` = subjects of each sample): sum(w z) / sqrt(sum(w^2)), z = probit(1 - p).

    The p-values must lie strictly inside (0, 1): pass mid-p values
    (:func:`signed_rank_mid_p`), whose z each sample's size bounds; an exact p of 1 (every
    difference negative) would need a clip, and any clip is a z the data cannot give.
    """
    p = np.asarray(p_values, dtype=float)
    weights = np.sqrt(np.asarray(n, dtype=float))
    if p.size == 0 or p.shape != weights.shape:
        raise ValueError(f"Stouffer needs one n per p-value, got {p.size} and {weights.size}")
    if not ((p > 0) & (p < 1)).all():
        raise ValueError(f"Stouffer needs p-values inside (0, 1) (mid-p), got {p.tolist()}")
    return float(np.sum(weights * stats.norm.isf(p)) / np.sqrt(np.sum(weights**2)))


def stouffer(p_values: np.ndarray, n: np.ndarray) -> float:
    """The combined one-sided p of :func:`stouffer_z`."""
    return float(stats.norm.sf(stouffer_z(p_values, n)))


@dataclass(frozen=True)
class CombinedComparison:
    """One comparison pooled over independent samples (tables with disjoint recordings)."""

    n_subjects: int
    k: int  # samples combined
    estimate: float  # Hodges-Lehmann over all the samples' subjects
    ci_low: float  # its exact signed-rank interval
    ci_high: float
    ci_level: float
    mean_difference: float  # over all subjects
    effect_size: float  # sqrt(n)-weighted mean of the samples' d_z
    p_stouffer: float  # one-sided (> 0), of the samples' mid-p values
    p_floor: float  # the smallest p_stouffer the samples' sizes allow
    z_stouffer: float = float("nan")  # its z; |z| <= z_floor
    z_floor: float = float("nan")  # the largest |z| the samples' sizes allow
    p_stouffer_less: float = float("nan")  # one-sided (< 0): 1 - p_stouffer
    p_two_sided: float = float("nan")
    margin: float = MARGIN
    p_equivalence: float = float("nan")  # over all the samples' subjects pooled
    equivalence_low: float = float("nan")
    equivalence_high: float = float("nan")
    interval_method: str = INTERVAL_METHOD


def combine(samples: list[np.ndarray], seed: int = 0, margin: float = MARGIN) -> CombinedComparison:
    """Pool independent samples of per-subject differences: each sample's one-sided
    signed-rank mid-p combined by Stouffer (both directions, two-sided p = 2 min), the shift,
    its intervals and the equivalence test over every subject at once.

    The samples must not share a recording (nor so a subject's evidence): Stouffer's Z
    assumes independent p-values, and a recording counted twice would count its evidence twice.
    """
    if not samples or any(len(s) == 0 for s in samples):
        raise ValueError("combining needs a non-empty list of non-empty samples")
    n = np.array([len(s) for s in samples])
    pooled = np.concatenate(samples).astype(float)
    estimate, low, high, level = hodges_lehmann(pooled)
    effects = np.array([standardised_effect(s) for s in samples])
    weights = np.sqrt(n)
    defined = np.isfinite(effects)
    effect = (
        float(np.sum(weights[defined] * effects[defined]) / weights[defined].sum())
        if defined.any()
        else float("nan")
    )
    mid_p = np.array([signed_rank_mid_p(s) for s in samples])
    z = stouffer_z(mid_p, n)
    z_floor = stouffer_z(np.array([2.0 ** -(int(m) + 1) for m in n]), n)
    greater, less = float(stats.norm.sf(z)), float(stats.norm.cdf(z))
    return CombinedComparison(
        n_subjects=int(n.sum()),
        k=len(samples),
        estimate=estimate,
        ci_low=low,
        ci_high=high,
        ci_level=level,
        mean_difference=float(pooled.mean()),
        effect_size=effect,
        p_stouffer=greater,
        p_floor=float(stats.norm.sf(z_floor)),
        z_stouffer=z,
        z_floor=z_floor,
        p_stouffer_less=less,
        p_two_sided=two_sided(greater, less),
        **_equivalence(pooled, margin, seed),
    )
