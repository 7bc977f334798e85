"""Scale-out: launchers compose, parallel jobs share one SQLite store, a real tracking server;
docs/mlflow.md's cluster commands are the ones the cluster check runs.

The end-to-end tests are slow-marked: each runs the smoke experiment. The cluster itself (SLURM,
PostgreSQL, an mlflow server on it) is benchmarks/cluster_check.sh's, run by ``make
cluster-check``.
"""

import json
import re
import shutil
from pathlib import Path

import mlflow
import pytest
from mlflow.tracking import MlflowClient
from omegaconf import OmegaConf

from chatemg.cli.adapt import main as adapt_main
from chatemg.cli.infer import main as infer_main
from chatemg.config import compose_job

from builders import mlflow_server, run_bench, smoke_job_count

INTENTS = ("relax", "open", "close")
ROOT = Path(__file__).resolve().parents[1]
SLURM = "hydra_plugins.hydra_submitit_launcher.submitit_launcher.SlurmLauncher"


@pytest.mark.parametrize(
    ("launcher", "target"),
    [
        ("joblib", "hydra_plugins.hydra_joblib_launcher.joblib_launcher.JoblibLauncher"),
        ("slurm", SLURM),
        ("slurm_cpu", SLURM),
    ],
)
def test_launchers_compose(launcher, target):
    cfg = compose_job(["experiment=smoke", f"hydra/launcher={launcher}"], with_hydra=True)
    assert cfg.hydra.launcher._target_ == target


def test_the_cpu_launcher_is_the_gpu_one_without_its_gpu():
    def launcher(name):
        cfg = compose_job(["experiment=smoke", f"hydra/launcher={name}"], with_hydra=True)
        return OmegaConf.to_container(cfg.hydra.launcher)  # unresolved: no sweep id here

    gpu, cpu = launcher("slurm"), launcher("slurm_cpu")
    assert gpu["gpus_per_node"] == 1 and cpu["gpus_per_node"] is None
    assert {k for k in gpu if gpu[k] != cpu[k]} == {"gpus_per_node", "cpus_per_task", "mem_gb"}


def shell_commands(text: str) -> list[str]:
    """The commands of a bash text: continued lines joined, comments and blank lines left out,
    runs of blanks as one."""
    commands = []
    for line in text.replace("\\\n", " ").splitlines():
        line = re.sub(r"\s+#\s.*$", "", line).strip()
        if line and not line.startswith("#"):
            commands.append(" ".join(line.split()))
    return commands


def test_every_command_of_the_cluster_section_is_one_the_cluster_check_runs():
    """docs/mlflow.md's cluster commands, each as it stands in benchmarks/cluster_check.sh (the
    check runs it there, with its own values for the variables the docs explain)."""
    text = (ROOT / "docs" / "mlflow.md").read_text()
    section = text[text.index("- **On a cluster**") : text.index("- **Generator training")]
    shown = shell_commands("\n".join(re.findall(r"```bash\n(.*?)```", section, re.S)))
    assert len(shown) >= 5
    script = shell_commands((ROOT / "benchmarks" / "cluster_check.sh").read_text())
    missing = [command for command in shown if not any(command in line for line in script)]
    assert not missing


def check_smoke_runs(uri: str) -> None:
    mlflow.set_tracking_uri(uri)
    runs = mlflow.search_runs(experiment_names=["chatemg"], filter_string="tags.sweep_id LIKE '%'")
    assert len(runs) == smoke_job_count() and set(runs["status"]) == {"FINISHED"}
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
def test_train_on_one_machine_adapt_and_infer_on_another_through_the_server(
    tmp_path, monkeypatch, capsys
):
    """The two-machine workflow: the smoke sweep against a real server with one store; the
    store deleted; from another folder with an empty store, adapt by run id and by registered
    models, then infer the bundle by its model URI on another recording."""
    lab = tmp_path / "lab"
    lab.mkdir()
    with mlflow_server(tmp_path) as uri:
        result = run_bench(lab, "experiment=smoke", env={"MLFLOW_TRACKING_URI": uri}, timeout=1200)
        assert result.returncode == 0, result.stderr[-3000:]
        check_smoke_runs(uri)
        assert list((tmp_path / "artifacts").rglob("recordings.csv"))  # stored by the server
        assert not (lab / "mlartifacts").exists()
        client = MlflowClient(tracking_uri=uri)
        registered = {m.name for m in mlflow.search_registered_models()}
        generators = {f"chatemg-generator-simulated-{i}" for i in INTENTS}
        assert generators <= registered
        shutil.rmtree(lab / "store")

        clinic = tmp_path / "clinic"
        clinic.mkdir()
        monkeypatch.chdir(clinic)
        monkeypatch.setenv("CHATEMG_STORE", str(clinic / "cache"))
        runs = mlflow.search_runs(
            experiment_names=["chatemg"], filter_string="tags.method = 'synthetic'"
        )
        # no window flags: the lengths come from the runs that trained the generators
        common = ["--dataset", "simulated", "--tracking-uri", uri, "--n-synthetic", "10"]
        by_run = ["S1/session1/B/rec1", "--run-id", runs["run_id"].iloc[0], "--out", "b1"]
        assert adapt_main([*by_run, *common]) == 0, capsys.readouterr().err
        keys = {p.name for p in (clinic / "cache").iterdir() if (p / "meta.json").is_file()}
        assert len(keys) == 3  # fetched from the server, checked, cached
        assert not (lab / "store").exists()
        shutil.rmtree(clinic / "cache")
        models = ",".join(f"{i}=models:/chatemg-generator-simulated-{i}/1" for i in INTENTS)
        by_model = ["S1/session1/B/rec1", "--generators", models, "--out", "b2"]
        assert adapt_main([*by_model, *common]) == 0, capsys.readouterr().err
        printed = capsys.readouterr().out
        bundle_uri = next(w for w in printed.split() if w.startswith("models:/chatemg-bundle"))
        assert len(list((clinic / "cache").iterdir())) == 3
        shutil.rmtree(clinic / "b2")
        infer = [bundle_uri, "S2/session1/B/rec1", "--dataset", "simulated",
                 "--tracking-uri", uri, "--json", "--out", "pred.csv"]  # fmt: skip
        assert infer_main(infer) == 0, capsys.readouterr().err
        summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
        assert summary["recording"] == "S2/session1/B/rec1" and summary["predictions"] > 100
        adapt_runs = client.search_runs(
            [client.get_experiment_by_name("chatemg-adapt").experiment_id]
        )
        assert {r.info.status for r in adapt_runs} == {"FINISHED"} and len(adapt_runs) == 2
