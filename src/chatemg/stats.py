"""The paper's statistics over per-recording accuracies (METHOD.md section 8), as pure functions.

Accuracy is scored per intent-inferral recording; a subject's cell is the mean +- std over its
recordings, a method's average is the mean over subjects, and the synthetic method is compared
with each baseline by a one-sided Wilcoxon rank-sum test over all recordings pooled
(``scipy.stats.ranksums``, alternative "greater": is the synthetic method's distribution
shifted up?).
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
