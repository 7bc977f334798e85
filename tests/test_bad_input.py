"""The bad-input catalogue of chatemg-bench: one case per input, each a user can act on.

Every case runs the app through its Hydra entry point (in-process) and must exit with status
2, say what is wrong in one line naming the file or config key, print no traceback, and leave
no MLflow run RUNNING; one contract test (slow) checks the same in the shell, in a subprocess.
(Readers' bad files are catalogued beside their readers: test_chatemg_csv, test_myoarmband,
test_ciil; the report's in test_report.)
"""

import shutil
from pathlib import Path

import mlflow
import pytest

from builders import (
    SMOKE_SYNTHETIC_JOB,
    bench,
    envelope_for,
    free_port,
    pooled_scores_once,
    protocol_labels,
    run_bench,
    tracking_uri,
    write_authors_csv,
)

TINY = ["experiment=single", "data.options.n_subjects=2", "data.options.recordings_per_condition=1",
        "tsne_max_iter=250"]  # fmt: skip


def short_relax_folder(root: Path) -> Path:
    """Two patients whose first motions hold no 256-step stretch of relax."""
    labels = protocol_labels(relax_first=1.0, relax=1.0)
    for patient in ("P01", "P02"):
        write_authors_csv(root / patient / "rec1.csv", labels, envelope_for(labels))
    return root


CASES = {
    "unknown-dataset": (
        [*TINY, "method=self", "data.name=nope"], "unknown dataset 'nope'",
    ),
    "missing-data-root": (
        ["experiment=single", "data=myoarmband", "data.root=/nonexistent/myo", "method=self"],
        "/nonexistent/myo",
    ),
    "scenario-selects-nothing": (
        [*TINY, "method=self", "+scenario.spec.held_out_subjects=[S99]"],
        "held-out subject(s) ['S99'] have no intent-inferral recording",
    ),
    "negative-n-synthetic": ([*TINY, "n_synthetic=-1"], "n_synthetic must be >= 0"),
    "prompt-as-long-as-the-window": (
        [*TINY, "prompt_length=256"], "prompt_length (256) must lie between 0 and window.length",
    ),
    "support-budget-under-a-window": (
        [*TINY, "method=self", "scenario.support_seconds=1.0"],
        "the minimum is support_seconds=2.56",
    ),
    "unknown-transfer-dataset": (
        ["experiment=single", "scenario=transfer", "scenario.train_data=nope", "method=self"],
        "scenario.train_data='nope' is not a data config",
    ),
}  # fmt: skip


def check_bad_input(result, tmp_path: Path, message: str) -> None:
    assert result.returncode == 2, result.stderr[-2000:]
    assert "Traceback" not in result.stderr
    lines = [line for line in result.stderr.splitlines() if message in line]
    assert len(lines) == 1, result.stderr[-2000:]
    db = tmp_path / "m.db"
    if db.exists():
        mlflow.set_tracking_uri(f"sqlite:///{db}")
        runs = mlflow.search_runs(search_all_experiments=True)
        assert "RUNNING" not in set(runs.get("status", []))


@pytest.mark.parametrize("case", sorted(CASES))
def test_bad_config(tmp_path, case):
    args, message = CASES[case]
    result = bench(tmp_path, *args)
    check_bad_input(result, tmp_path, message)
    assert result.stderr.strip().splitlines()[-1].startswith("[failed]")


@pytest.mark.slow
def test_the_shell_sees_exit_2_one_line_and_no_traceback(tmp_path):
    """The contract, as a user's shell sees it: the real process, its status and stderr (with
    the slow suite: a fresh interpreter imports torch, Lightning and MLflow, ~12 CPU s; the
    default suite checks the same in-process, test_bad_config)."""
    args, message = CASES["missing-data-root"]
    result = run_bench(tmp_path, *args)
    check_bad_input(result, tmp_path, message)
    assert result.stderr.strip().splitlines()[-1].startswith("[failed]")


def test_a_support_set_missing_an_intent(tmp_path):
    root = short_relax_folder(tmp_path / "patients")
    result = bench(
        tmp_path, "experiment=single", "data=chatemg_csv", f"data.root={root}",
        "scenario=subject", "method=self", "window.single_intent=true",
    )  # fmt: skip
    check_bad_input(result, tmp_path, "has no 256-sample window of intent(s) relax")


@pytest.mark.parametrize(
    ("uri", "message"),
    [
        (f"http://127.0.0.1:{free_port()}", "is unreachable"),
        ("./mlruns", "is a file store"),
    ],
    ids=["unreachable-server", "file-store"],
)
def test_bad_tracking_uri(tmp_path, uri, message):
    result = bench(tmp_path, *TINY, "method=self", env={"MLFLOW_TRACKING_URI": uri})
    check_bad_input(result, tmp_path, message)


def test_a_corrupt_generator_in_the_store_is_retrained(smoke_sweep, tmp_path):
    folder, _ = smoke_sweep
    shutil.copytree(folder / "store", tmp_path / "store")  # the shared smoke store stays intact
    weights = sorted((tmp_path / "store").glob("*/model.pt"))
    assert len(weights) == 3
    weights[0].write_bytes(b"not a checkpoint")
    # the sweep's own windows again (the retrained generator is the same model): their
    # discriminative scores are read back where this process scored them for the sweep
    with pytest.warns(RuntimeWarning, match="stored generator unreadable"), pooled_scores_once():
        result = bench(tmp_path, *SMOKE_SYNTHETIC_JOB)
    assert result.returncode == 0, result.stderr[-2000:]
    mlflow.set_tracking_uri(tracking_uri(tmp_path))
    (run,) = (row for _, row in mlflow.search_runs(experiment_names=["chatemg"]).iterrows())
    assert run["status"] == "FINISHED"
    assert (run["metrics.generators_trained"], run["metrics.generators_reused"]) == (1, 2)
