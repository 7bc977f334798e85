"""The session's windows per intent follow the measured dose of windows (issue 40 item 2)."""

import json
from pathlib import Path

import pytest

from chatemg.cli.adapt import n_synthetic, parser
from chatemg.errors import ConfigError
from chatemg.paper import N_SYNTHETIC
from chatemg.report.window_count import choose_from_report, choose_window_count
from chatemg.session.adapt import default_n_synthetic, session_windows_table, windows_reason

ROOT = Path(__file__).resolve().parents[1]


def row(classifier: str, verdict: str | None, where: str = "pooled", variant: str = "") -> dict:
    return {"classifier": classifier, "verdict": verdict, "where": where, "variant": variant,
            "estimate": -0.041, "ci_low": -0.06, "ci_high": -0.023, "n_subjects": 39,
            "contrast": "ChatEMG - Self (balanced)"}  # fmt: skip


def test_a_count_is_kept_only_where_its_windows_were_shown_to_help():
    """Issue 47 item 4: 0 (Self (balanced)) where ChatEMG hurts, is equivalent or undecided;
    the study's count where it helps; the pooled row speaks for its classifier."""
    summary = [
        row("lda", "hurts", "condition/myo"), row("lda", "hurts"),
        row("rf", "helps", "condition/myo"), row("rf", "helps"),
        row("lda_features", "helps", "condition/myo"), row("lda_features", "inconclusive"),
        row("svm", "equivalent"), row("knn", None),  # no verdict: left out
    ]  # fmt: skip
    choice = choose_window_count(summary, study_dose=50, report="reports/x")
    assert choice.per_classifier == {"lda": 0, "lda_features": 0, "rf": 50, "svm": 0}
    assert choice.why["lda"] == (
        "0 windows per intent: ChatEMG - Self (balanced) hurts, -4.1 [-6.0, -2.3] points over"
        " 39 subjects (pooled, reports/x)"
    )
    dosed = [
        row("rf", "helps", "c/m", "n_synthetic=200"),
        row("rf", "helps", "c/m", "n_synthetic=50"),
    ]
    assert choose_window_count(dosed, 50, "r").per_classifier == {"rf": 200}  # the largest row's


def test_a_report_that_decided_nothing_is_refused():
    with pytest.raises(ValueError, match="decided nothing"):
        choose_window_count([row("lda", None)], 50, "r")


def test_the_shipped_counts_are_the_ones_the_report_they_name_gives():
    table = session_windows_table()
    report = json.loads((ROOT / table["report"]).read_text())
    choice = choose_from_report(report, str(Path(table["report"]).parent))
    assert table["per_classifier"] == choice.per_classifier
    assert table["why"] == choice.why
    assert table["unmeasured"] == N_SYNTHETIC


def test_adapt_defaults_to_the_classifiers_count_and_the_paper_is_one_flag_away():
    common = ["rec.csv", "--run-id", "r", "--out", "b"]
    table = session_windows_table()["per_classifier"]
    for classifier, count in table.items():
        args = parser().parse_args([*common, "--classifier", classifier])
        assert n_synthetic(args) == count == default_n_synthetic(classifier)
    assert default_n_synthetic("lda_svd") == N_SYNTHETIC
    assert "did not measure lda_svd" in windows_reason("lda_svd")
    paper = parser().parse_args([*common, "--paper-windows"])
    assert n_synthetic(paper) == N_SYNTHETIC
    assert n_synthetic(parser().parse_args([*common, "--n-synthetic", "7"])) == 7
    assert n_synthetic(parser().parse_args([*common, "--n-synthetic", "0"])) == 0
    with pytest.raises(ConfigError, match="must be >= 0"):
        n_synthetic(parser().parse_args([*common, "--n-synthetic", "-1"]))
    with pytest.raises(SystemExit):  # one or the other
        parser().parse_args([*common, "--paper-windows", "--n-synthetic", "7"])
