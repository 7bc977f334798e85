"""chatemg-report: tables and figures rebuilt from MLflow, statistics recomputed, bad input.

The smoke sweep (run once per session) checks the whole path from a real benchmark; small
hand-made tracking stores check the statistics and every bad input quickly.
"""

import json
import math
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
    assert by_method["Self"]["p_values"] == {"ChatEMG": pytest.approx(expected, rel=1e-12)}
    assert by_method["ChatEMG"]["p_values"] == {}
    assert by_method["Self"]["subject_mean"]["B"] == pytest.approx(0.625)
    assert by_method["ChatEMG"]["average"] == pytest.approx((0.85 + 0.85) / 2)
    markdown = (tmp_path / "r" / "report.md").read_text()
    assert "SIMULATED" in markdown.splitlines()[0]
    assert f"| LDA | Self | 55.0 ± 5.0 | 62.5 ± 7.5 | 58.8 | **{format_p(expected)}** |" in markdown
    assert "| LDA | ChatEMG | 85.0 ± 5.0 | 85.0 ± 10.0 | **85.0** | – |" in markdown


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
    for stem in ("accuracy", "quality"):
        assert (out / "figures" / f"{stem}.png").stat().st_size > 10_000
        assert (out / "figures" / f"{stem}.pdf").is_file()
    assert list(out.glob("figures/runs/*/tsne.png"))
    markdown = (out / "report.md").read_text()
    rows = _markdown_rows(markdown, "| Classifier | Method |")
    assert len(rows) == 9 and len({(r[0], r[1]) for r in rows}) == 9
    for row in rows:
        average, p = float(row[-2]), row[-1]
        assert 0 <= average <= 100
        assert row[1] == "ChatEMG (tiny)" or math.isfinite(float(p))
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
    (table,) = json.loads((tmp_path / "r" / "report.json").read_text())["tables"]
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
        for name, p in row["p_values"].items():
            assert name == "ChatEMG (tiny)"
            mine = accuracies(row["run_id"])["accuracy"]
            theirs = accuracies(synthetic[row["classifier"]]["run_id"])["accuracy"]
            expected = stats.ranksums(theirs, mine, alternative="greater").pvalue
            assert p == pytest.approx(expected, rel=1e-12)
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
    assert points[2]["p_over_self"] == pytest.approx(expected, rel=1e-12)
    assert points[2]["accuracy"] == pytest.approx(np.mean(pooled))
    assert points[2]["nrmse"] == pytest.approx(0.3)
    assert (out / "figures" / "ablation.png").stat().st_size > 10_000
    markdown = (out / "report.md").read_text()
    assert "## Design choices (ablation)" in markdown
    assert f"| temperature | 1.0 | 85.0 ± 7.9 | **{format_p(expected)}** | 0.300 |" in markdown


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


def test_the_quality_table_bolds_what_beats_its_baselines(store, tmp_path):
    uri, client, experiment = store
    log_run(client, experiment, "s1", tmp_path, method="self", classifier="lda", accuracies=SELF)
    quality = {
        "nll/open": 2.0, "nll_floor/open": 2.5, "energy/open": 0.30,
        "energy_persistence/open": 0.40, "energy_random_walk/open": 0.35,
        "energy_nearest/open": 0.25, "nrmse/open": 0.05, "nrmse_persistence/open": 0.04,
        "discriminative/open": 0.1, "nll/close": 3.0, "nll_floor/close": 2.7,
        "energy/close": 0.5, "energy_persistence/close": 0.45,
        "energy_random_walk/close": 0.6, "tstr": 0.62,
    }  # fmt: skip
    log_run(
        client, experiment, "s1", tmp_path, method="synthetic", classifier="lda",
        generator="chatemg", accuracies=SYNTHETIC, metrics=quality,
    )  # fmt: skip
    out = tmp_path / "r"
    assert report_main(["--tracking-uri", uri, "--out", str(out)]) == 0
    markdown = (out / "report.md").read_text()
    rows = _markdown_rows(markdown, "| Dataset | Scenario | Generator | Intent | NLL |")
    by_intent = {row[3]: row for row in rows}
    assert set(by_intent) == {"open", "close"}
    assert by_intent["open"][4:10] == ["2.000", "2.500", "0.300", "0.400", "0.350", "0.250"]
    assert by_intent["open"][-1] == "62.0" and by_intent["close"][9] == "–"
    assert "| open | **2.000** | 2.500 | **0.300** | 0.400 |" in markdown
    assert "| close | 3.000 | 2.700 | 0.500 | 0.450 |" in markdown  # neither beats its baseline
    assert (out / "figures" / "quality.png").stat().st_size > 10_000
    numbers = json.loads((out / "report.json").read_text())["quality"]
    assert numbers[0]["values"]["energy_nearest"] == {"open": 0.25}
