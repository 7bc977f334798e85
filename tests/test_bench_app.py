"""chatemg-bench end to end: configs compose, runs land in MLflow, failures are contained.

The app runs in-process through Hydra's entry point (a temporary working folder, SQLite store
and generator store per test), and everything is checked through MLflow's own API.
"""

import os
import signal
import subprocess
import sys
from pathlib import Path

import mlflow
import numpy as np
import pandas as pd
import pytest
from mlflow.tracking import MlflowClient

from chatemg.bench import figures
from chatemg.bench.job import method_class
from chatemg.bench.naming import cell_name
from chatemg.bench.sources import data_source
from chatemg.bench.spec import TrainingMethod
from chatemg.config import group_options
from chatemg.tracking import DISCRIMINATIVE_METRICS
from chatemg.zoo.store import TRAINING, GeneratorStore

from builders import (
    SHORT_WINDOWS,
    SMOKE_SYNTHETIC_JOB,
    bench,
    bench_env,
    composed,
    smoke_job_count,
    wait_for,
)

RF_SELF_FLOOR = 0.7  # measured 0.842 on the smoke sweep (chance 1/3)
TINY = ["data.options.n_subjects=2", "data.options.recordings_per_condition=1", "tsne_max_iter=250"]
GROUPS = ["data", "scenario", "generator", "classifier", "method", "trainer", "experiment"]


@pytest.mark.parametrize(
    "override", [f"{g}={o}" for g in GROUPS for o in group_options(g)], ids=lambda o: o
)
def test_every_config_composes(override):
    first = ["experiment=single"] if not override.startswith("experiment=") else []
    cfg = composed(*first, override)
    assert issubclass(method_class(cfg), TrainingMethod)
    assert cfg.hydra.runtime.choices["generator"]


def runs(tmp_path: Path):
    """The job runs of the store in ``tmp_path`` (a sweep's parent run carries no sweep_id)."""
    mlflow.set_tracking_uri(f"sqlite:///{tmp_path}/m.db")
    table = mlflow.search_runs(experiment_names=["chatemg"], output_format="pandas")
    return table[table["tags.sweep_id"].notna()] if "tags.sweep_id" in table else table


def test_smoke_experiment_records_one_complete_run_per_job(smoke_sweep):
    tmp_path, result = smoke_sweep
    assert result.returncode == 0, result.stderr[-3000:]
    table = runs(tmp_path)
    assert len(table) == smoke_job_count() and set(table["status"]) == {"FINISHED"}
    names = set(table["tags.mlflow.runName"])
    assert "condition/synthetic[chatemg_tiny]/rf" in names and "condition/self/lda" in names
    assert set(table["tags.simulated"]) == {"true"} and table["tags.sweep_id"].nunique() == 1
    assert set(table["tags.method"]) == {"self", "self_balanced", "finetune", "synthetic"}
    assert set(table["tags.classifier"]) == {"lda", "lda_features", "rf", "transformer"}
    assert table["metrics.accuracy"].between(0, 1).all()
    assert table.filter(like="metrics.accuracy/").notna().all().all()
    synthetic = table[table["tags.method"] == "synthetic"]
    assert synthetic["metrics.nrmse/open"].notna().all()
    assert synthetic["metrics.nrmse_persistence/close"].notna().all()
    for metric in ("nll", "nll_floor", "energy", "energy_persistence", "energy_random_walk",
                   "energy_nearest", *DISCRIMINATIVE_METRICS, "nll_floor_momentum",
                   "fidelity/ac1_changes", "fidelity/ac1_changes_real"):  # fmt: skip
        assert synthetic[f"metrics.{metric}/relax"].notna().all(), metric
    assert (synthetic["metrics.energy/open"] > 0).all()
    assert synthetic["metrics.tstr"].between(0, 1).all()  # NaN is not between
    assert synthetic["metrics.trtr"].between(0, 1).all()
    assert table.loc[table["tags.method"] != "synthetic", "metrics.tstr"].isna().all()
    low, high = (
        synthetic["metrics.discriminative_ci_low/close"],
        synthetic["metrics.discriminative_ci_high/close"],
    )
    assert (low <= synthetic["metrics.discriminative_accuracy/close"]).all()
    assert (synthetic["metrics.discriminative_accuracy/close"] <= high).all() and (high <= 1).all()
    # every classifier scores the same windows with the same seed: one discriminative score
    # (the sweep's pooled_scores_once serves a score again only to the same windows and seed)
    assert synthetic["metrics.discriminative_accuracy/open"].nunique() == 1
    assert (
        synthetic["metrics.generators_trained"] + synthetic["metrics.generators_reused"] == 3
    ).all()
    assert synthetic["metrics.generators_reused"].sum() == 9  # trained once, reused 3 times
    client = MlflowClient(tracking_uri=f"sqlite:///{tmp_path}/m.db")
    run_id = synthetic["run_id"].iloc[0]
    artifacts = {
        a.path for d in ("results", "figures", "config") for a in client.list_artifacts(run_id, d)
    }
    assert {"results/recordings.csv", "figures/tsne.png", "figures/samples.png"} <= artifacts
    assert "config/config.yaml" in artifacts
    params = client.get_run(run_id).data.params
    assert params["n_synthetic"] == "30" and params["generator.model.name"] == "chatemg_tiny"


def test_a_strong_cell_is_well_above_chance_on_the_simulator(smoke_sweep):
    """RF on the support set alone separates the simulator's intents: a label or window
    misalignment anywhere in the protocol would drop it to chance (1/3)."""
    tmp_path, result = smoke_sweep
    assert result.returncode == 0, result.stderr[-3000:]
    table = runs(tmp_path).set_index("tags.mlflow.runName")
    assert table.loc["condition/self/rf", "metrics.accuracy"] > RF_SELF_FLOOR
    for subject in table.filter(like="metrics.accuracy/").columns:
        assert table.loc["condition/self/rf", subject] > RF_SELF_FLOOR - 0.1, subject


@pytest.mark.slow
def test_a_job_failing_after_its_generators_trained_ends_failed(tmp_path, monkeypatch):
    def broken(*args, **kwargs):
        raise RuntimeError("classifier exploded")

    monkeypatch.setattr("chatemg.bench.methods.SyntheticMethod.train", broken)
    result = bench(
        tmp_path, "experiment=single", *TINY, *SHORT_WINDOWS, "method=synthetic",
        "generator=chatemg_tiny", "n_synthetic=4",
        "nrmse_windows=2", "nrmse_recordings=1",
    )  # fmt: skip
    assert result.returncode == 1
    (run,) = runs(tmp_path).to_dict("records")
    assert run["status"] == "FAILED" and "classifier exploded" in run["tags.error"]
    assert len(list((tmp_path / "store").glob("*/model.pt"))) == 3  # trained, kept for reuse


@pytest.mark.slow
def test_sigterm_ends_the_run_failed(tmp_path):
    """A scheduler's time limit (SIGTERM) mid-training: the run ends FAILED, the job exits."""
    env = {**os.environ, **bench_env(tmp_path)}
    log = tmp_path / "job.log"
    with log.open("w") as out:
        child = subprocess.Popen(
            [sys.executable, "-m", "chatemg.bench.app", "experiment=single", *TINY,
             "method=synthetic", "generator=chatemg_tiny", "generator.train.max_steps=100000",
             "generator.train.patience=100000"],
            cwd=tmp_path, env=env, stdout=out, stderr=subprocess.STDOUT,
        )  # fmt: skip
    # a generator's first checkpoint: the job's run exists and its training is under way
    checkpoints = tmp_path / "store" / TRAINING
    wait_for(lambda: any(checkpoints.glob("*/last.ckpt")), "a generator checkpoint", child, log)
    child.send_signal(signal.SIGTERM)
    child.wait(timeout=120)
    assert child.returncode != 0, log.read_text()[-2000:]
    (run,) = runs(tmp_path).to_dict("records")
    assert run["status"] == "FAILED"
    assert "terminated by signal SIGTERM" in run["tags.error"]


@pytest.mark.slow
def test_a_failing_job_ends_failed_while_its_sibling_finishes(tmp_path):
    result = bench(
        tmp_path, "-m", "experiment=single", "method=self", "classifier=lda",
        "n_synthetic=0,-1", *TINY,
    )  # fmt: skip
    assert result.returncode == 1
    assert "n_synthetic must be >= 0" in result.stderr
    table = runs(tmp_path).set_index("params.n_synthetic")
    assert table.loc["0", "status"] == "FINISHED"
    assert table.loc["-1", "status"] == "FAILED"
    assert "n_synthetic must be >= 0" in table.loc["-1", "tags.error"]


def test_bad_input_in_a_single_run_exits_2_in_one_line(tmp_path):
    result = bench(tmp_path, "experiment=single", "prompt_length=300", *TINY)
    assert result.returncode == 2
    assert "prompt_length (300)" in result.stderr and "Traceback" not in result.stderr
    assert set(runs(tmp_path)["status"]) == {"FAILED"}


@pytest.mark.slow
def test_same_config_and_seed_give_identical_metrics(smoke_sweep, tmp_path):
    """The smoke sweep's synthetic LDA job again, alone, in a fresh folder and store: its
    generators train again from scratch, and every metric equals the sweep's."""
    folder, _ = smoke_sweep
    result = bench(tmp_path, *SMOKE_SYNTHETIC_JOB)
    assert result.returncode == 0, result.stderr[-3000:]
    (again,) = (row for _, row in runs(tmp_path).iterrows())
    table = runs(folder)
    (first,) = (
        row
        for _, row in table[table["tags.mlflow.runName"] == again["tags.mlflow.runName"]].iterrows()
    )
    assert again["metrics.generators_trained"] == 3  # trained again, not read from a store
    metrics = [c for c in first.index if c.startswith("metrics.") and pd.notna(first[c])]
    assert len(metrics) > 20 and all(again[m] == first[m] for m in metrics)


@pytest.mark.parametrize(
    ("scenario", "dataset"),
    [("condition", "myoarmband"), ("session", "ciil"), ("subject", "myoarmband")],
)
def test_public_data_routes_each_scenario_to_its_dataset(scenario, dataset):
    cfg = composed("experiment=public", f"scenario={scenario}")
    source = data_source(cfg)
    assert source.name == dataset and source.spec.held_out_subjects


def test_cell_names_mention_the_generator_only_for_the_synthetic_method():
    assert cell_name("subject", "synthetic", "jitter", "rf") == "subject/synthetic[jitter]/rf"
    assert cell_name("subject", "self", "none", "rf") == "subject/self/rf"


@pytest.mark.parametrize(
    ("dataset", "scenario"), [("myoarmband", "condition"), ("ciil", "session")]
)
def test_a_job_reads_each_public_layout_through_its_config(tmp_path, request, dataset, scenario):
    root = request.getfixturevalue(f"{dataset}_root")
    result = bench(
        tmp_path, "experiment=single", f"data={dataset}", f"data.root={root}",
        f"scenario={scenario}", "method=self", "classifier=lda",
    )  # fmt: skip
    assert result.returncode == 0, result.stderr[-3000:]
    table = runs(tmp_path)
    assert list(table["status"]) == ["FINISHED"] and list(table["tags.dataset"]) == [dataset]


def test_a_tsne_embedding_is_computed_once_per_content_and_budget(tmp_path, monkeypatch):
    calls = []

    def counted(points, seed, max_iter):
        calls.append(max_iter)
        return points[:, :2] * seed

    monkeypatch.setattr(figures, "tsne_embedding", counted)
    points = np.arange(40.0).reshape(10, 4)
    embed = figures.cached_tsne(GeneratorStore(tmp_path), seed=3, max_iter=250)
    first = embed(points)
    np.testing.assert_array_equal(embed(points.copy()), first)  # another job, same windows
    embed(points + 1)
    figures.cached_tsne(GeneratorStore(tmp_path), seed=3, max_iter=500)(points)
    assert calls == [250, 250, 500]
