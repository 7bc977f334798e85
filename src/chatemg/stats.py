"""Statistics over per-recording accuracies (docs/method.md section 8), as pure functions.

Accuracy is scored per intent-inferral recording; a subject's cell is the mean +- std over its
recordings, a method's average is the mean over subjects, and the synthetic method is compared
with each baseline by a one-sided Wilcoxon rank-sum test over all recordings pooled
(``scipy.stats.ranksums``, alternative "greater": is the synthetic method's distribution
shifted up?) - the paper's test, kept for comparison with its tables. Since every method is
scored on the same recordings, the benchmark's own comparisons are paired (below).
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


# ---- paired comparisons, as biosignal benchmarks make them (MOABB's meta-analysis) ------------
#
# Every method of a table is scored on the same recordings, so a comparison is a set of
# per-recording differences (synthetic minus baseline). On them: the one-sided Wilcoxon
# signed-rank test by sign flipping (exact to EXACT_MAX recordings, seeded Monte Carlo above),
# the mean difference with a percentile-bootstrap 95 % interval, the standardised mean
# difference ``mean / std`` of the differences (MOABB's "smd", Cohen's d_z); Holm's step-down
# correction over a table's comparisons; and Stouffer's combination of one comparison across
# scenarios and datasets, each weighted by the square root of its number of recordings (the
# weights that make a weighted Z test optimal for samples of unequal size; MOABB's too).

#: The signed-rank test enumerates all sign flips up to EXACT_MAX differences, else draws N_FLIPS.
EXACT_MAX = 16
N_FLIPS = 2**16
N_BOOTSTRAP = 10_000
CONFIDENCE = 0.95
#: p-values are kept inside (P_FLOOR, 1 - P_FLOOR) before Stouffer's probit, so that a
#: comparison with every difference negative (exact p = 1) weighs in finitely.
P_FLOOR = 1e-12


@dataclass(frozen=True)
class PairedComparison:
    """A method against a baseline over the recordings both were scored on."""

    n: int  # paired recordings
    mean_difference: float  # synthetic - baseline, in accuracy units (0..1)
    ci_low: float
    ci_high: float
    effect_size: float  # mean / std (ddof 1) of the differences; NaN when undefined
    p_signed_rank: float  # one-sided: the differences are shifted above 0


def signed_rank_greater(differences: np.ndarray, seed: int = 0) -> float:
    """One-sided Wilcoxon signed-rank p-value that ``differences`` lie above zero.

    Zero differences are dropped (Wilcoxon's convention), ties share mid-ranks, and the null
    distribution is that of the statistic under every sign flip of the ranks: enumerated
    exactly for up to ``EXACT_MAX`` nonzero differences, else from ``N_FLIPS`` seeded random
    flips (the p-value then counts the observed statistic, so it is never 0). No nonzero
    difference means no evidence either way: p = 1.
    """
    d = np.asarray(differences, dtype=float)
    if d.size == 0 or not np.isfinite(d).all():
        raise ValueError(f"the signed-rank test needs finite differences, got {d.tolist()}")
    d = d[d != 0]
    if d.size == 0:
        return 1.0
    ranks = stats.rankdata(np.abs(d))
    observed = ranks[d > 0].sum()
    if d.size <= EXACT_MAX:  # every one of the 2**n sign patterns
        signs = (np.arange(2**d.size)[:, None] >> np.arange(d.size)) & 1
        return float(np.mean(signs @ ranks >= observed - 1e-9))
    signs = np.random.default_rng(seed).random((N_FLIPS, d.size)) < 0.5
    return float((1 + np.sum(signs @ ranks >= observed - 1e-9)) / (1 + N_FLIPS))


def bootstrap_mean_ci(
    values: np.ndarray,
    seed: int = 0,
    n_resamples: int = N_BOOTSTRAP,
    confidence: float = CONFIDENCE,
    strata: np.ndarray | None = None,
) -> tuple[float, float]:
    """Percentile-bootstrap interval of the mean of ``values`` (seeded).

    With ``strata`` each resample draws within every stratum as many values as it holds (a
    stratified bootstrap), so a mean pooled over scenarios keeps each scenario's share.
    """
    values = np.asarray(values, dtype=float)
    if values.size == 0:
        raise ValueError("the bootstrap needs at least one value")
    strata = np.zeros(values.size, dtype=int) if strata is None else np.asarray(strata)
    rng = np.random.default_rng(seed)
    totals = np.zeros(n_resamples)
    for stratum in np.unique(strata):
        members = values[strata == stratum]
        picks = rng.integers(0, members.size, (n_resamples, members.size))
        totals += members[picks].sum(axis=1)
    means = totals / values.size
    tail = (1 - confidence) / 2 * 100
    low, high = np.percentile(means, [tail, 100 - tail])
    return float(low), float(high)


def standardised_effect(differences: np.ndarray) -> float:
    """Mean over standard deviation (ddof 1) of paired differences; NaN when it is undefined
    (one difference, or all equal)."""
    d = np.asarray(differences, dtype=float)
    spread = d.std(ddof=1) if d.size > 1 else 0.0
    return float(d.mean() / spread) if spread > 0 else float("nan")


def paired_comparison(
    synthetic: np.ndarray, baseline: np.ndarray, seed: int = 0
) -> PairedComparison:
    """The comparison of paired accuracies (same recordings, same order)."""
    synthetic, baseline = np.asarray(synthetic, float), np.asarray(baseline, float)
    if synthetic.shape != baseline.shape or synthetic.size == 0:
        raise ValueError(
            f"paired accuracies must be two equal non-empty vectors, got {synthetic.shape}"
            f" and {baseline.shape}"
        )
    d = synthetic - baseline
    low, high = bootstrap_mean_ci(d, seed)
    return PairedComparison(
        n=int(d.size),
        mean_difference=float(d.mean()),
        ci_low=low,
        ci_high=high,
        effect_size=standardised_effect(d),
        p_signed_rank=signed_rank_greater(d, seed),
    )


def holm(p_values: np.ndarray) -> np.ndarray:
    """Holm's step-down adjusted p-values (same order as given), controlling the
    family-wise error over the comparisons of one table."""
    p = np.asarray(p_values, dtype=float)
    if p.size == 0:
        return p
    order = np.argsort(p, kind="stable")
    scaled = p[order] * (p.size - np.arange(p.size))
    adjusted = np.empty_like(p)
    adjusted[order] = np.minimum(np.maximum.accumulate(scaled), 1.0)
    return adjusted


def stouffer(p_values: np.ndarray, n: np.ndarray) -> float:
    """One-sided p-values of independent samples combined by Stouffer's weighted Z,
    weights ``sqrt(n)`` (``n`` = recordings of each sample)."""
    p = np.clip(np.asarray(p_values, dtype=float), P_FLOOR, 1 - P_FLOOR)
    weights = np.sqrt(np.asarray(n, dtype=float))
    if p.size == 0 or p.shape != weights.shape:
        raise ValueError(f"Stouffer needs one n per p-value, got {p.size} and {weights.size}")
    return float(stats.combine_pvalues(p, method="stouffer", weights=weights).pvalue)


@dataclass(frozen=True)
class CombinedComparison:
    """One comparison pooled over samples (scenarios, datasets)."""

    n: int
    k: int  # samples combined
    mean_difference: float  # over all recordings (each sample weighs by its recordings)
    ci_low: float  # stratified bootstrap, strata = samples
    ci_high: float
    effect_size: float  # sqrt(n)-weighted mean of the samples' standardised effects
    p_stouffer: float


def combine(samples: list[np.ndarray], p_values: list[float], seed: int = 0) -> CombinedComparison:
    """Pool the per-recording differences of ``samples`` and their one-sided p-values."""
    if not samples or len(samples) != len(p_values):
        raise ValueError("combining needs one p-value per non-empty list of samples")
    n = np.array([len(s) for s in samples])
    pooled = np.concatenate(samples).astype(float)
    low, high = bootstrap_mean_ci(pooled, seed, strata=np.repeat(np.arange(len(samples)), n))
    effects = np.array([standardised_effect(s) for s in samples])
    weights = np.sqrt(n)
    defined = np.isfinite(effects)
    effect = (
        float(np.sum(weights[defined] * effects[defined]) / weights[defined].sum())
        if defined.any()
        else float("nan")
    )
    return CombinedComparison(
        n=int(n.sum()),
        k=len(samples),
        mean_difference=float(pooled.mean()),
        ci_low=low,
        ci_high=high,
        effect_size=effect,
        p_stouffer=stouffer(np.asarray(p_values), n),
    )
