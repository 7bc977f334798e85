"""chatemg-report: tables and figures rebuilt from MLflow, statistics recomputed, bad input.

The smoke sweep (run once per session) checks the whole path from a real benchmark; small
hand-made tracking stores check the statistics and every bad input quickly.
"""

import json
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from mlflow.artifacts import download_artifacts
from mlflow.tracking import MlflowClient
from scipy import stats

from chatemg.cli.report import main as report_main
from chatemg.report.tables import format_p


def log_run(
    client: MlflowClient, experiment_id: str, sweep_id: str, tmp_path: Path, *,
    method: str, classifier: str, accuracies: dict[str, list[float]],
    generator: str = "none", scenario: str = "condition", dataset: str = "simulated",
    status: str = "FINISHED", results: bool = True, overrides: tuple[str, ...] = (),
    extra_tags: dict[str, str] | None = None, metrics: dict[str, float] | None = None,
    pure: dict[str, list[float]] | None = None,
) -> str:  # fmt: skip
    """A run shaped like a benchmark job's, with its per-recording results."""
    tags = {
        "dataset": dataset, "scenario": scenario, "method": method, "generator": generator,
        "classifier": classifier, "sweep_id": sweep_id,
        "simulated": str(dataset == "simulated").lower(), "git_sha": "abc123",
        "command": "chatemg-bench -m something",
        "overrides": json.dumps([f"method={method}", f"classifier={classifier}", *overrides]),
        **(extra_tags or {}),
    }  # fmt: skip
    middle = f"{method}[{generator}]" if method == "synthetic" else method
    run = client.create_run(experiment_id, run_name=f"{scenario}/{middle}/{classifier}", tags=tags)
    if results:
        rows = [
            {"subject": s, "recording": f"{s}/r{i}", "accuracy": a}
            | ({"accuracy_pure": pure[s][i]} if pure else {})
            for s, values in accuracies.items()
            for i, a in enumerate(values)
        ]
        path = tmp_path / "recordings.csv"
        pd.DataFrame(rows).to_csv(path, index=False)
        client.log_artifact(run.info.run_id, str(path), "results")
    for key, value in (metrics or {}).items():
        client.log_metric(run.info.run_id, key, value)
    client.set_terminated(run.info.run_id, status)
    return run.info.run_id


@pytest.fixture
def store(tmp_path):
    uri = f"sqlite:///{tmp_path}/m.db"
    client = MlflowClient(tracking_uri=uri)
    return uri, client, client.create_experiment("chatemg")


SELF = {"A": [0.5, 0.6], "B": [0.55, 0.7]}
SYNTHETIC = {"A": [0.8, 0.9], "B": [0.75, 0.95]}


def test_p_values_and_subject_means_are_recomputed_from_the_runs(store, tmp_path):
    uri, client, experiment = store
    log_run(client, experiment, "s1", tmp_path, method="self", classifier="lda", accuracies=SELF)
    log_run(
        client, experiment, "s1", tmp_path, method="synthetic", generator="chatemg",
        classifier="lda", accuracies=SYNTHETIC,
    )  # fmt: skip
    assert report_main(["--tracking-uri", uri, "--out", str(tmp_path / "r")]) == 0
    numbers = json.loads((tmp_path / "r" / "report.json").read_text())
    (table,) = numbers["tables"]
    by_method = {row["method"]: row for row in table["rows"]}
    pooled_self = [a for values in SELF.values() for a in values]
    pooled_synthetic = [a for values in SYNTHETIC.values() for a in values]
    expected = stats.ranksums(pooled_synthetic, pooled_self, alternative="greater").pvalue
    assert expected < 0.05
    (comparison,) = by_method["Self"]["comparisons"].values()
    assert list(by_method["Self"]["comparisons"]) == ["ChatEMG"]
    assert comparison["p_ranksum"] == pytest.approx(expected, rel=1e-12)
    # paired by recording: differences 0.3 0.3 0.2 0.25, all four positive -> exact p 1/16;
    # one comparison in the table, so Holm leaves it as it is
    differences = np.array([0.3, 0.3, 0.2, 0.25])
    assert comparison["n"] == 4 and comparison["mean_difference"] == pytest.approx(0.2625)
    assert comparison["p_signed_rank"] == comparison["p_holm"] == pytest.approx(1 / 16)
    assert comparison["effect_size"] == pytest.approx(0.2625 / differences.std(ddof=1))
    assert 0.2 - 1e-9 <= comparison["ci_low"] < 0.2625 < comparison["ci_high"] <= 0.3 + 1e-9
    assert by_method["ChatEMG"]["comparisons"] == {}
    assert by_method["Self"]["subject_mean"]["B"] == pytest.approx(0.625)
    assert by_method["ChatEMG"]["average"] == pytest.approx((0.85 + 0.85) / 2)
    (combined,) = numbers["combined"]
    assert (combined["classifier"], combined["synthetic"], combined["baseline"]) == (
        "lda", "ChatEMG", "Self",
    )  # fmt: skip
    assert combined["p_stouffer"] == pytest.approx(1 / 16)  # one table: its own p
    markdown = (tmp_path / "r" / "report.md").read_text()
    assert "SIMULATED" in markdown.splitlines()[0]
    row = f"| LDA | Self | 55.0 ± 5.0 | 62.5 ± 7.5 | 58.8 | 0.062 | **{format_p(expected)}** |"
    assert row in markdown
    assert "| LDA | ChatEMG | 85.0 ± 5.0 | 85.0 ± 10.0 | **85.0** | – | – |" in markdown
    assert "| LDA | ChatEMG | Self | 4 | **+26.2 [" in markdown
    assert "| adapted to: condition on simulated | 2 subjects, 4 recordings |" in markdown
    assert (tmp_path / "r" / "figures" / "forest.png").stat().st_size > 10_000


def test_holm_runs_over_a_tables_comparisons_and_stouffer_over_its_scenarios(store, tmp_path):
    from chatemg.stats import holm, stouffer

    uri, client, experiment = store
    jitter = {"A": [0.6, 0.5], "B": [0.6, 0.72]}
    for scenario in ("condition", "session"):
        for method, generator, accuracies in (
            ("self", "none", SELF), ("synthetic", "chatemg", SYNTHETIC),
            ("synthetic", "jitter", jitter),
        ):  # fmt: skip
            log_run(
                client, experiment, "s1", tmp_path, method=method, classifier="lda",
                generator=generator, accuracies=accuracies, scenario=scenario,
            )  # fmt: skip
    assert report_main(["--tracking-uri", uri, "--out", str(tmp_path / "r")]) == 0
    numbers = json.loads((tmp_path / "r" / "report.json").read_text())
    assert [t["scenario"] for t in numbers["tables"]] == ["condition", "session"]
    table = numbers["tables"][0]
    found = [c for row in table["rows"] for c in row["comparisons"].values()]
    assert len(found) == 4  # ChatEMG and Jitter over Self, each over the other
    raw = np.array([c["p_signed_rank"] for c in found])
    np.testing.assert_allclose([c["p_holm"] for c in found], holm(raw))
    assert sorted({c["p_holm"] for c in found} - {1.0}) != []  # not all capped: it can fail
    (combined,) = (
        c for c in numbers["combined"] if (c["synthetic"], c["baseline"]) == ("ChatEMG", "Self")
    )
    per_table = combined["per_table"]
    assert sorted(per_table) == ["condition/simulated", "session/simulated"]
    p = [per_table[k]["p_signed_rank"] for k in sorted(per_table)]
    assert combined["p_stouffer"] == pytest.approx(stouffer(np.array(p), np.array([4, 4])))
    assert combined["n"] == 8 and combined["k"] == 2


def test_pure_accuracy_gets_tables_and_comparisons_of_its_own(store, tmp_path):
    uri, client, experiment = store
    self_pure = {"A": [0.7, 0.8], "B": [0.75, 0.9]}
    synthetic_pure = {"A": [0.9, 0.95], "B": [0.7, 1.0]}
    for method, accuracies, pure in (
        ("self", SELF, self_pure),
        ("synthetic", SYNTHETIC, synthetic_pure),
    ):
        log_run(
            client, experiment, "s1", tmp_path, method=method, classifier="lda",
            generator="chatemg" if method == "synthetic" else "none", accuracies=accuracies,
            pure=pure,
        )  # fmt: skip
    out = tmp_path / "r"
    assert report_main(["--tracking-uri", uri, "--out", str(out)]) == 0
    numbers = json.loads((out / "report.json").read_text())
    assert [t["metric"] for t in numbers["tables"]] == ["accuracy", "accuracy_pure"]
    pure_table = numbers["tables"][1]
    by_method = {row["method"]: row for row in pure_table["rows"]}
    assert by_method["Self"]["subject_mean"] == pytest.approx({"A": 0.75, "B": 0.825})
    (comparison,) = by_method["Self"]["comparisons"].values()
    # differences 0.2 0.15 -0.05 0.1: ranks 4 3 1 2, W+ = 9 of 10 -> 2 of 16 patterns
    assert comparison["mean_difference"] == pytest.approx(0.1)
    assert comparison["p_signed_rank"] == pytest.approx(2 / 16)
    assert {c["metric"] for c in numbers["combined"]} == {"accuracy", "accuracy_pure"}
    for name in ("tables/condition.tex", "tables/condition-pure.tex", "figures/accuracy-pure.png"):
        assert (out / name).is_file(), name
    assert (out / "figures" / "forest-accuracy-pure.png").is_file()
    assert "single-intent query windows" in (out / "report.md").read_text()


def test_simulated_and_real_runs_never_share_a_table(store, tmp_path):
    uri, client, experiment = store
    for dataset in ("simulated", "myoarmband"):
        log_run(
            client, experiment, "s1", tmp_path, method="self", classifier="rf",
            accuracies=SELF, dataset=dataset,
        )  # fmt: skip
    assert report_main(["--tracking-uri", uri, "--out", str(tmp_path / "r")]) == 0
    numbers = json.loads((tmp_path / "r" / "report.json").read_text())
    assert [(t["dataset"], t["simulated"]) for t in numbers["tables"]] == [
        ("myoarmband", False),
        ("simulated", True),
    ]
    assert "simulated and real" in numbers["title"]
    tables = sorted(p.name for p in (tmp_path / "r" / "tables").iterdir())
    assert tables == ["condition-myoarmband.tex", "condition-simulated.tex"]


def test_runs_differing_in_other_overrides_get_tables_of_their_own(store, tmp_path):
    uri, client, experiment = store
    for seconds in ("1.3", "null"):
        for method in ("self", "synthetic"):
            log_run(
                client, experiment, "s1", tmp_path, method=method, classifier="lda",
                generator="jitter" if method == "synthetic" else "none", accuracies=SELF,
                overrides=(f"scenario.support_seconds={seconds}", "data.root=/same"),
            )  # fmt: skip
    assert report_main(["--tracking-uri", uri, "--out", str(tmp_path / "r")]) == 0
    numbers = json.loads((tmp_path / "r" / "report.json").read_text())
    assert [t["variant"] for t in numbers["tables"]] == [
        "scenario.support_seconds=1.3",
        "scenario.support_seconds=null",
    ]
    assert all(len(t["rows"]) == 2 for t in numbers["tables"])
    tables = sorted(p.name for p in (tmp_path / "r" / "tables").iterdir())
    assert tables == [
        "condition-simulated-support_seconds-1.3.tex",
        "condition-simulated-support_seconds-null.tex",
    ]


def test_the_latest_sweep_is_the_default(store, tmp_path):
    uri, client, experiment = store
    log_run(client, experiment, "old", tmp_path, method="self", classifier="lda", accuracies=SELF)
    log_run(client, experiment, "new", tmp_path, method="self", classifier="rf", accuracies=SELF)
    assert report_main(["--tracking-uri", uri, "--out", str(tmp_path / "r")]) == 0
    assert json.loads((tmp_path / "r" / "report.json").read_text())["sweep_id"] == "new"


@pytest.mark.parametrize(
    ("args", "finished", "results", "message"),
    [
        (["--experiment", "nope"], True, True, "experiment 'nope' does not exist"),
        (["--sweep-id", "nope"], True, True, "has no sweep 'nope'"),
        ([], False, True, "has no FINISHED run"),
        ([], True, False, "has no readable results/recordings.csv"),
    ],
    ids=["unknown-experiment", "unknown-sweep", "no-finished-run", "no-results"],
)
def test_bad_input_is_one_line_exit_2_and_keeps_the_old_report(
    store, tmp_path, capsys, args, finished, results, message
):
    uri, client, experiment = store
    log_run(
        client, experiment, "s1", tmp_path, method="self", classifier="lda", accuracies=SELF,
        status="FINISHED" if finished else "FAILED", results=results,
    )  # fmt: skip
    out = tmp_path / "r"
    out.mkdir()
    (out / "report.md").write_text("the previous report\n")
    assert report_main(["--tracking-uri", uri, "--out", str(out), *args]) == 2
    error = capsys.readouterr().err.strip()
    assert error.startswith("chatemg-report: error:") and message in error
    assert len(error.splitlines()) == 1
    assert (out / "report.md").read_text() == "the previous report\n"
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".r.")) == []


def _markdown_rows(markdown: str, header_start: str) -> list[list[str]]:
    lines = markdown.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith(header_start))
    rows = []
    for line in lines[start + 2 :]:
        if not line.startswith("|"):
            break
        rows.append([cell.strip().strip("*") for cell in line.strip("|").split("|")])
    return rows


def test_report_of_the_smoke_sweep(smoke_sweep):
    folder, result = smoke_sweep
    assert result.returncode == 0, result.stderr[-3000:]
    uri = f"sqlite:///{folder}/m.db"
    out = folder / "report"
    assert report_main(["--tracking-uri", uri, "--out", str(out)]) == 0
    for name in ("report.md", "report.html", "report.json", "tables/condition.tex"):
        assert (out / name).is_file(), name
    for stem in ("accuracy", "nrmse"):
        assert (out / "figures" / f"{stem}.png").stat().st_size > 10_000
        assert (out / "figures" / f"{stem}.pdf").is_file()
    assert list(out.glob("figures/runs/*/tsne.png"))
    markdown = (out / "report.md").read_text()
    rows = _markdown_rows(markdown, "| Classifier | Method |")
    assert len(rows) == 9 and len({(r[0], r[1]) for r in rows}) == 9
    for row in rows:  # ..., Average, p Holm (ChatEMG (tiny) >), p rank-sum, paper (...)
        average, p_holm, p_ranksum = float(row[-3]), row[-2], row[-1]
        assert 0 <= average <= 100
        if row[1] != "ChatEMG (tiny)":
            assert 0 < float(p_ranksum) <= 1 and 0 < float(p_holm) <= 1
    assert (out / "tables" / "condition-pure.tex").is_file()  # accuracy_pure has its table
    assert (out / "figures" / "forest.png").stat().st_size > 10_000
    html = (out / "report.html").read_text()
    assert "data:image/png;base64," in html and 'src="figures/' not in html
    assert "\\toprule" in (out / "tables" / "condition.tex").read_text()

    # the multirun wrote the same report itself when it ended
    (sweep_folder,) = (folder / "reports").iterdir()
    assert (sweep_folder / "report.md").is_file()
    assert f"report: {(sweep_folder / 'report.md').resolve()}" in result.stdout


def test_smoke_report_numbers_match_the_runs(smoke_sweep, tmp_path):
    folder, result = smoke_sweep
    assert result.returncode == 0, result.stderr[-3000:]
    uri = f"sqlite:///{folder}/m.db"
    assert report_main(["--tracking-uri", uri, "--out", str(tmp_path / "r")]) == 0
    tables = json.loads((tmp_path / "r" / "report.json").read_text())["tables"]
    assert [t["metric"] for t in tables] == ["accuracy", "accuracy_pure"]
    table = tables[0]
    client = MlflowClient(tracking_uri=uri)

    def accuracies(run_id: str) -> pd.DataFrame:
        path = download_artifacts(
            run_id=run_id, artifact_path="results/recordings.csv", dst_path=str(tmp_path),
            tracking_uri=uri,
        )  # fmt: skip
        return pd.read_csv(path, dtype={"subject": str})

    rows = table["rows"]
    synthetic = {r["classifier"]: r for r in rows if r["method"] == "ChatEMG (tiny)"}
    checked = 0
    for row in rows:
        metrics = client.get_run(row["run_id"]).data.metrics
        for subject, mean in row["subject_mean"].items():
            assert mean == pytest.approx(metrics[f"accuracy/{subject}"], abs=1e-12)
        for name, comparison in row["comparisons"].items():
            assert name == "ChatEMG (tiny)"
            mine = accuracies(row["run_id"]).set_index(["fold", "recording"])["accuracy"]
            theirs = accuracies(synthetic[row["classifier"]]["run_id"])
            theirs = theirs.set_index(["fold", "recording"])["accuracy"]
            expected = stats.ranksums(theirs, mine, alternative="greater").pvalue
            assert comparison["p_ranksum"] == pytest.approx(expected, rel=1e-12)
            difference = (theirs - mine).dropna()
            assert comparison["n"] == len(difference) == len(mine)
            assert comparison["mean_difference"] == pytest.approx(difference.mean(), abs=1e-12)
            assert comparison["ci_low"] <= comparison["mean_difference"] <= comparison["ci_high"]
            assert comparison["p_signed_rank"] <= comparison["p_holm"] <= 1
            checked += 1
    assert checked == 6  # Self and Fine-tune for each of the 3 classifiers
    assert np.isfinite([r["average"] for r in rows]).all()
    assert re.search(r"sweep id\s+: \S+", (tmp_path / "r" / "report.md").read_text())


def test_an_ablation_sweep_reports_each_knob_against_self(store, tmp_path):
    uri, client, experiment = store
    runs = [("reference", "self", "self", SELF), ("temperature", "1.0", "synthetic", SYNTHETIC)]
    runs.append(("temperature", "0.6", "synthetic", {"A": [0.4, 0.5], "B": [0.6, 0.65]}))
    for knob, value, method, accuracies in runs:
        values = {"nrmse/open": 0.2, "nrmse/close": 0.4, "nrmse_persistence/open": 0.3}
        values["nrmse_persistence/close"] = 0.5
        nrmse = {} if method == "self" else {"metrics": values}
        log_run(
            client, experiment, "s1", tmp_path, method=method, classifier="lda",
            generator="chatemg" if method == "synthetic" else "none", accuracies=accuracies,
            overrides=(f"+ablation={knob}_{value}",),
            extra_tags={"ablation_knob": knob, "ablation_value": value}, **nrmse,
        )  # fmt: skip
    out = tmp_path / "r"
    assert report_main(["--tracking-uri", uri, "--out", str(out)]) == 0
    points = json.loads((out / "report.json").read_text())["ablation"]
    assert [(p["knob"], p["value"]) for p in points] == [
        ("reference", "self"), ("temperature", "0.6"), ("temperature", "1.0"),
    ]  # fmt: skip
    pooled_self = [a for values in SELF.values() for a in values]
    pooled = [a for values in SYNTHETIC.values() for a in values]
    expected = stats.ranksums(pooled, pooled_self, alternative="greater").pvalue
    assert points[0]["p_over_self"] is None and points[0]["nrmse"] is None
    assert points[2]["p_ranksum"] == pytest.approx(expected, rel=1e-12)
    # paired over the recordings: temperature 1.0 gains on all four (exact p 1/16), 0.6 loses
    # on three (-0.1 -0.1 +0.05 -0.05: W+ = 1.5, p 15/16); Holm over the two: 2/16 and 15/16
    assert points[2]["p_signed_rank"] == pytest.approx(1 / 16)
    assert points[2]["p_over_self"] == pytest.approx(2 / 16)
    assert points[1]["p_over_self"] == pytest.approx(15 / 16)
    assert points[2]["mean_difference"] == pytest.approx(0.2625)
    assert points[2]["accuracy"] == pytest.approx(np.mean(pooled))
    assert points[2]["nrmse"] == pytest.approx(0.3)
    assert (out / "figures" / "ablation.png").stat().st_size > 10_000
    markdown = (out / "report.md").read_text()
    assert "## Design choices (ablation)" in markdown
    assert f"| temperature | 1.0 | 85.0 ± 7.9 | {format_p(2 / 16)} | 0.300 |" in markdown


def test_a_relative_out_folder_holds_the_runs_figures(store, tmp_path, monkeypatch):
    uri, client, experiment = store
    run_id = log_run(
        client, experiment, "s1", tmp_path, method="synthetic", generator="chatemg",
        classifier="lda", accuracies=SYNTHETIC,
    )  # fmt: skip
    figure = tmp_path / "tsne.png"
    figure.write_bytes(b"\x89PNG\r\n\x1a\n")
    client.log_artifact(run_id, str(figure), "figures")
    monkeypatch.chdir(tmp_path)
    assert report_main(["--tracking-uri", uri, "--out", "reports/r"]) == 0
    (copied,) = (tmp_path / "reports" / "r" / "figures" / "runs").glob("*/tsne.png")
    assert (
        str(copied.relative_to(tmp_path / "reports" / "r"))
        in (tmp_path / "reports" / "r" / "report.md").read_text()
    )


def test_a_variant_becomes_one_short_title_line_per_override():
    from chatemg.report.plots import _variant_lines

    variant = "scenario.query=later_recordings, scenario.support_seconds=1.3"
    assert _variant_lines(variant) == "\nquery=later_recordings\nsupport_seconds=1.3"
    assert _variant_lines("") == ""
