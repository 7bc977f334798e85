"""The session's windows per intent follow the measured dose of windows (issue 40 item 2)."""

import json
from pathlib import Path

import pytest

from chatemg.cli.adapt import parser, windows_per_intent
from chatemg.errors import ConfigError
from chatemg.report.window_count import choose_from_report, choose_window_count
from chatemg.session.adapt import (
    PAPER_WINDOWS_PER_INTENT,
    default_windows_per_intent,
    session_windows_table,
)

ROOT = Path(__file__).resolve().parents[1]


def row(n: int, classifier: str, estimate: float | None, single: bool = True) -> dict:
    variant = f"n_synthetic={n}, window.single_intent={single}"
    return {"dataset": "d", "scenario": "s", "variant": variant, "classifier": classifier,
            "estimate": estimate}  # fmt: skip


def test_the_smallest_count_within_the_margin_of_the_best_and_the_largest_over_settings():
    summary = [
        row(50, "lda", -0.05), row(200, "lda", -0.015), row(1000, "lda", 0.0),  # 200 is within
        row(50, "lda", -0.01, single=False), row(1000, "lda", 0.0, single=False),  # 50 is
        row(50, "rf", 0.03), row(200, "rf", 0.0), row(1000, "rf", 0.04),  # 50 is, 200 is not
        row(200, "svm", None),  # no estimate: left out
    ]  # fmt: skip
    choice = choose_window_count(summary, margin=0.02)
    assert choice.per_classifier == {"lda": 200, "rf": 50}
    assert choice.doses == (50, 200, 1000)
    assert choice.per_row["d / s / window.single_intent=False / lda"] == 50


def test_a_report_without_a_dose_of_windows_is_refused():
    with pytest.raises(ValueError, match="measured no dose"):
        choose_window_count([{"variant": "", "estimate": 0.1, "classifier": "lda"}], 0.02)


def test_the_shipped_counts_are_the_ones_the_report_they_name_gives():
    table = session_windows_table()
    report = json.loads((ROOT / table["report"]).read_text())
    assert table["per_classifier"] == choose_from_report(report).per_classifier
    assert table["unmeasured"] == PAPER_WINDOWS_PER_INTENT


def test_adapt_defaults_to_the_classifiers_count_and_the_paper_is_one_flag_away():
    common = ["rec.csv", "--run-id", "r", "--out", "b"]
    table = session_windows_table()["per_classifier"]
    for classifier, count in table.items():
        args = parser().parse_args([*common, "--classifier", classifier])
        assert windows_per_intent(args) == count == default_windows_per_intent(classifier)
    assert default_windows_per_intent("lda_features") == PAPER_WINDOWS_PER_INTENT
    paper = parser().parse_args([*common, "--paper-windows"])
    assert windows_per_intent(paper) == PAPER_WINDOWS_PER_INTENT
    assert windows_per_intent(parser().parse_args([*common, "--n-synthetic", "7"])) == 7
    with pytest.raises(ConfigError, match="must be >= 1"):
        windows_per_intent(parser().parse_args([*common, "--n-synthetic", "0"]))
    with pytest.raises(SystemExit):  # one or the other
        parser().parse_args([*common, "--paper-windows", "--n-synthetic", "7"])
