"""Per-subject summaries and the one-sided rank-sum test, on known numbers."""

import math

import numpy as np
import pandas as pd
import pytest

from chatemg.stats import ranksum_greater, summarize_subjects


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
