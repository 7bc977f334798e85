"""Per-subject summaries and the one-sided rank-sum test, on known numbers."""

import numpy as np
import pandas as pd
import pytest
from scipy import stats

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
    with pytest.raises(ValueError):
        summarize_subjects(pd.DataFrame({"subject": [], "accuracy": []}))


def test_ranksum_is_one_sided_greater():
    better, worse = np.array([0.8, 0.85, 0.9, 0.95]), np.array([0.5, 0.55, 0.6, 0.65])
    p = ranksum_greater(better, worse)
    assert p < 0.05 and ranksum_greater(worse, better) > 0.95
    assert p == pytest.approx(stats.ranksums(better, worse, alternative="greater").pvalue)
    with pytest.raises(ValueError):
        ranksum_greater(better, np.array([]))
