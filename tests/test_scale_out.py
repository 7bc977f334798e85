"""Scale-out: launchers compose, parallel jobs share one SQLite store, a real tracking server.

The two end-to-end tests are slow-marked: each runs the smoke experiment (9 jobs).
"""

import subprocess
import sys
import time
import urllib.request

import mlflow
import pytest
from mlflow.tracking import MlflowClient

from chatemg.config import compose_job

from builders import free_port, run_bench


@pytest.mark.parametrize(
    ("launcher", "target"),
    [
        ("joblib", "hydra_plugins.hydra_joblib_launcher.joblib_launcher.JoblibLauncher"),
        ("slurm", "hydra_plugins.hydra_submitit_launcher.submitit_launcher.SlurmLauncher"),
    ],
)
def test_launchers_compose(launcher, target):
    cfg = compose_job(["experiment=smoke", f"hydra/launcher={launcher}"], with_hydra=True)
    assert cfg.hydra.launcher._target_ == target


def check_smoke_runs(uri: str) -> None:
    mlflow.set_tracking_uri(uri)
    runs = mlflow.search_runs(experiment_names=["chatemg"])
    assert len(runs) == 9 and set(runs["status"]) == {"FINISHED"}
    assert runs["tags.sweep_id"].nunique() == 1
    client = MlflowClient(tracking_uri=uri)
    for run_id in runs["run_id"]:
        assert {a.path for a in client.list_artifacts(run_id, "results")} == {
            "results/recordings.csv"
        }


@pytest.mark.slow
def test_two_parallel_workers_on_one_sqlite_store(tmp_path):
    result = run_bench(
        tmp_path, "experiment=smoke", "hydra/launcher=joblib", "hydra.launcher.n_jobs=2",
        "trainer.threads=1", timeout=1200,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr[-3000:]
    assert "database is locked" not in result.stderr
    check_smoke_runs(f"sqlite:///{tmp_path}/m.db")


@pytest.mark.slow
def test_the_smoke_experiment_against_a_real_mlflow_server(tmp_path):
    port = free_port()
    server = subprocess.Popen(
        [sys.executable, "-m", "mlflow", "server", "--host", "127.0.0.1", "--port", str(port),
         "--backend-store-uri", f"sqlite:///{tmp_path}/server.db",
         "--artifacts-destination", str(tmp_path / "artifacts"), "--workers", "1"],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
    )  # fmt: skip
    uri = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            try:
                urllib.request.urlopen(f"{uri}/health", timeout=2).close()
                break
            except OSError:
                assert server.poll() is None, server.stderr.read().decode()[-2000:]
                time.sleep(0.5)
        result = run_bench(
            tmp_path, "experiment=smoke", env={"MLFLOW_TRACKING_URI": uri}, timeout=1200
        )
        assert result.returncode == 0, result.stderr[-3000:]
        check_smoke_runs(uri)
        assert list((tmp_path / "artifacts").rglob("recordings.csv"))  # stored by the server
        assert not (tmp_path / "mlartifacts").exists()
    finally:
        server.terminate()
        server.wait(timeout=30)
