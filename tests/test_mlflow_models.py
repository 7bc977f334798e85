"""MLflow as its users expect it: sweeps as parent runs, datasets, generators and bundles as
registered models that travel through the tracking server, one model per role with versions,
served outside this checkout."""

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import mlflow
import numpy as np
import pytest
from hydra.utils import instantiate
from mlflow.models import Model
from mlflow.tracking import MlflowClient
from omegaconf import OmegaConf

from chatemg import mlflow_models
from chatemg.cli.models import main as models_main
from chatemg.config import group_option
from chatemg.data.simulated import example_windows
from chatemg.generators.trivial import Nearest, RandomWalk
from chatemg.intents import Intent
from chatemg.zoo.registry import (
    EXAMPLE_PROMPT_LENGTH,
    EXAMPLE_PROMPTS,
    KEY_TAG,
    ModelRegistry,
    complete_prompts,
    entry_meta,
)
from chatemg.zoo.reuse import fit_or_load, load_entry
from chatemg.zoo.store import GeneratorStore, StoreIntegrityError

from builders import smoke_job_count, tracking_uri

GENERATOR = "chatemg-generator-simulated-{}"  # one registered model per dataset and intent
ROLE = "chatemg-generator-constructed-open"
ROOT = Path(__file__).resolve().parents[1]
TRIVIAL = "chatemg.generators.trivial"


def smoke_uri(smoke_sweep) -> str:
    folder, result = smoke_sweep
    assert result.returncode == 0, result.stderr[-3000:]
    return f"sqlite:///{folder}/m.db"


def test_each_smoke_job_is_a_child_of_its_sweep_run_with_datasets_and_a_commit(smoke_sweep):
    uri = smoke_uri(smoke_sweep)
    client = MlflowClient(tracking_uri=uri)
    experiment = client.get_experiment_by_name("chatemg")
    assert experiment.tags["mlflow.experimentKind"] == "custom_model_development"
    runs = client.search_runs([experiment.experiment_id], max_results=100)
    (parent,) = [r for r in runs if "sweep_parent" in r.data.tags]
    jobs = [r for r in runs if "sweep_id" in r.data.tags]
    assert len(jobs) == smoke_job_count() and parent.info.status == "FINISHED"
    assert parent.data.metrics["runs_finished"] == len(jobs)
    assert parent.data.metrics["wall_seconds"] > 0
    report = {a.path for a in client.list_artifacts(parent.info.run_id, "report")}
    assert {"report/report.md", "report/report.json"} <= report
    for job in jobs:
        assert job.data.tags["mlflow.parentRunId"] == parent.info.run_id
        assert len(job.data.tags["mlflow.source.git.commit"]) == 40 or (
            job.data.tags["git_sha"] == "unknown"
        )
        contexts = {
            d.dataset.name: next(t.value for t in d.tags if t.key == "mlflow.data.context")
            for d in job.inputs.dataset_inputs
        }
        assert contexts["simulated/condition/evaluation"] == "evaluation"
        pooled = job.data.tags["method"] in ("finetune", "synthetic")
        assert ("simulated/condition/training" in contexts) == pooled


def test_the_smoke_sweeps_generators_are_registered_models_of_the_runs_that_trained_them(
    smoke_sweep,
):
    uri = smoke_uri(smoke_sweep)
    client = MlflowClient(tracking_uri=uri)
    names = {m.name for m in client.search_registered_models()}
    assert {GENERATOR.format(i) for i in ("relax", "open", "close")} <= names
    version = client.get_model_version(GENERATOR.format("open"), "1")
    run = client.get_run(version.run_id)
    assert run.data.tags["method"] == "synthetic" and run.data.metrics["generators_trained"] == 3
    assert version.tags["intent"] == "open" and version.tags["pool"] == "condition-all"
    assert version.tags["generator"] == "chatemg_tiny"
    assert int(version.tags["steps"]) > 0
    key = version.tags[KEY_TAG]
    folder, _ = smoke_sweep
    assert key in json.loads(run.data.tags["generators"])["all"].values()
    assert (folder / "store" / key / "model.pt").is_file()


@pytest.mark.slow
def test_a_logged_generator_gives_the_same_samples_in_a_fresh_process(smoke_sweep, tmp_path):
    uri = smoke_uri(smoke_sweep)
    folder, _ = smoke_sweep
    version = MlflowClient(tracking_uri=uri).get_model_version(GENERATOR.format("close"), "1")
    prompts = np.random.default_rng(0).integers(80, 400, (3, 38, 8))
    np.save(tmp_path / "prompts.npy", prompts)
    script = (
        "import sys, mlflow, numpy as np\n"
        "mlflow.set_tracking_uri(sys.argv[1])\n"
        "model = mlflow.pyfunc.load_model(sys.argv[2])\n"
        "out = model.predict(np.load(sys.argv[3]), params={'length': 64, 'seed': 7})\n"
        "np.save(sys.argv[4], out)\n"
    )
    subprocess.run(
        [sys.executable, "-c", script, uri, f"models:/{version.name}/1",
         str(tmp_path / "prompts.npy"), str(tmp_path / "out.npy")],
        check=True, capture_output=True, cwd=tmp_path,
    )  # fmt: skip
    fresh = np.load(tmp_path / "out.npy")
    local = load_entry(folder / "store" / version.tags[KEY_TAG])
    expected = complete_prompts(local, prompts, length=64, seed=7)
    assert fresh.shape == (3, 64, 8) and fresh.dtype == np.int64
    np.testing.assert_array_equal(fresh, expected)
    np.testing.assert_array_equal(fresh[:, :38], prompts)
    assert not np.array_equal(expected, complete_prompts(local, prompts, length=64, seed=8))


@pytest.fixture
def entry(smoke_sweep, tmp_path):
    """A copy of one stored generator of the smoke sweep: (its key, its folder)."""
    folder, _ = smoke_sweep
    source = next(p for p in sorted((folder / "store").iterdir()) if (p / "meta.json").is_file())
    shutil.copytree(source, tmp_path / "entry")
    return source.name, tmp_path / "entry"


def test_an_entry_is_adopted_only_under_its_own_content_key(entry, tmp_path):
    key, folder = entry
    store = GeneratorStore(tmp_path / "cache")
    with pytest.raises(StoreIntegrityError, match=r"models:/x/1.*does not match") as refused:
        store.adopt("0" * 32, folder, "models:/x/1")
    assert "\n" not in str(refused.value)
    assert store.get("0" * 32) is None
    adopted = store.adopt(key, folder, "models:/x/1")
    assert entry_meta(adopted)["key"] == key and load_entry(adopted).network is not None


def test_an_entry_whose_files_changed_is_refused(entry, tmp_path):
    key, folder = entry
    weights = folder / "model.pt"
    data = bytearray(weights.read_bytes())
    data[len(data) // 2] ^= 0xFF  # one flipped byte in the middle of the weights
    weights.write_bytes(bytes(data))
    store = GeneratorStore(tmp_path / "cache")
    with pytest.raises(StoreIntegrityError, match="files do not match"):
        store.adopt(key, folder, "models:/x/1")
    assert store.get(key) is None


def test_a_registered_version_tagged_with_another_key_is_refused_in_one_line(
    smoke_sweep, tmp_path, capsys, monkeypatch
):
    """A registry whose tag and content disagree: chatemg-adapt refuses, exit 2, one line."""
    folder, _ = smoke_sweep
    db = tmp_path / "m.db"
    shutil.copy(folder / "m.db", db)  # a copy: the shared smoke store stays untouched
    uri = f"sqlite:///{db}"
    client = MlflowClient(tracking_uri=uri)
    name = GENERATOR.format("relax")
    client.set_model_version_tag(name, "1", KEY_TAG, "f" * 32)
    monkeypatch.setenv("CHATEMG_STORE", str(tmp_path / "cache"))
    from chatemg.cli.adapt import main as adapt_main

    uris = ",".join(f"{i}=models:/{GENERATOR.format(i)}/1" for i in ("relax", "open", "close"))
    code = adapt_main(["S1/session1/B/rec1", "--dataset", "simulated", "--generators", uris,
                       "--tracking-uri", uri, "--out", str(tmp_path / "b")])  # fmt: skip
    error = capsys.readouterr().err.strip()
    assert code == 2 and len(error.splitlines()) == 1, error
    assert "does not match" in error and name in error
    assert not (tmp_path / "b").exists()


def test_models_command_lists_generators_and_crowns_one_champion_per_intent(
    smoke_sweep, tmp_path, capsys
):
    folder, _ = smoke_sweep
    shutil.copy(folder / "m.db", tmp_path / "m.db")
    uri = f"sqlite:///{tmp_path}/m.db"
    assert models_main(["--tracking-uri", uri, "list", "--json"]) == 0
    rows = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert {r["intent"] for r in rows} == {"relax", "open", "close"}
    assert all(r["scores"]["energy"] > 0 and r["steps"] for r in rows)
    assert models_main(["--tracking-uri", uri, "champion"]) == 0
    printed = capsys.readouterr().out
    assert printed.count("@champion") == 3
    client = MlflowClient(tracking_uri=uri)
    for intent in ("relax", "open", "close"):
        champion = client.get_model_version_by_alias(GENERATOR.format(intent), "champion")
        assert int(champion.version) == 1


def register(uri: str, experiment: str, store: GeneratorStore, made, config, kind, pool) -> str:
    """Generator ``made`` (of ``kind``, rebuilt from ``config``) fitted on a small pool of
    intent open, stored and published by a run of its own to the model of its role (dataset
    ``constructed``); the run's id."""
    client = MlflowClient(tracking_uri=uri)
    run = client.create_run(experiment).info.run_id
    rng = np.random.default_rng(0)
    chunks = [rng.integers(10, 60, size=(300, 8)).astype(np.int16) for _ in range(4)]
    registry = ModelRegistry(uri, run, "constructed", kind)
    provenance = {"config": config, "scenario": pool}
    fit_or_load(made, chunks, Intent.OPEN, 0, store, provenance, remote=registry)
    return run


def download(uri: str, artifact_uri: str, destination: Path) -> Path:
    """A registered model's files (or one of them) from the store ``uri``."""
    with mlflow_models.tracking_uri(uri):  # models:/ URIs resolve on the fluent registry
        return Path(mlflow.artifacts.download_artifacts(artifact_uri, dst_path=str(destination)))


@pytest.fixture(scope="module")
def roles(tmp_path_factory):
    """Two trivial generators of one dataset and intent (other kinds, other pools): their
    tracking URI and the runs that registered them."""
    folder = tmp_path_factory.mktemp("roles")
    uri = tracking_uri(folder)
    client = MlflowClient(tracking_uri=uri)
    experiment = client.create_experiment("roles", artifact_location=str(folder / "artifacts"))
    store = GeneratorStore(folder / "store")
    runs = [
        register(uri, experiment, store, made, config, kind, pool)
        for made, config, kind, pool in (
            (RandomWalk(), {"_target_": f"{TRIVIAL}.RandomWalk"}, "random_walk", "condition"),
            (Nearest(k=3), {"_target_": f"{TRIVIAL}.Nearest", "k": 3}, "nearest", "session"),
        )
    ]  # fmt: skip
    return uri, runs


def test_the_generators_of_one_role_are_versions_of_one_model_and_the_champion_moves(roles, capsys):
    """A role (dataset, intent) is one registered model whatever pool or kind trained its
    versions; ``@champion`` is an alias among those versions and moves when scores change."""
    uri, runs = roles
    client = MlflowClient(tracking_uri=uri)
    assert [m.name for m in client.search_registered_models()] == [ROLE]
    versions = client.search_model_versions(f"name = '{ROLE}'")
    assert {int(v.version): (v.tags["generator"], v.tags["pool"]) for v in versions} == {
        1: ("random_walk", "condition"),
        2: ("nearest", "session"),
    }
    for run, energy in zip(runs, (2.0, 1.0), strict=True):
        client.log_metric(run, "energy/open", energy)
    assert models_main(["--tracking-uri", uri, "champion"]) == 0
    assert int(client.get_model_version_by_alias(ROLE, "champion").version) == 2
    time.sleep(0.01)  # the later value is the run's metric (MLflow keeps the latest)
    client.log_metric(runs[0], "energy/open", 0.5)
    assert models_main(["--tracking-uri", uri, "champion"]) == 0
    assert int(client.get_model_version_by_alias(ROLE, "champion").version) == 1
    assert capsys.readouterr().out.count(f"models:/{ROLE}@champion") == 2
    assert client.get_registered_model(ROLE).aliases == {"champion": 1}  # one holder


def test_a_logged_generator_carries_its_code_its_pins_and_a_simulated_input_example(
    roles, tmp_path
):
    uri, _ = roles
    local = download(uri, f"models:/{ROLE}/1", tmp_path)
    assert (local / "code" / "chatemg" / "zoo" / "registry.py").is_file()
    assert not list((local / "code").rglob("__pycache__"))
    pins = (local / "requirements.txt").read_text().split()
    assert "torch==2.13.0" in pins and not [p for p in pins if p.startswith("chatemg")]
    assert all("==" in p for p in pins if not p.startswith("-"))
    example = Model.load(local).load_input_example(local)
    expected = example_windows(EXAMPLE_PROMPTS, EXAMPLE_PROMPT_LENGTH, [Intent.OPEN])
    np.testing.assert_array_equal(example, expected)


def fresh_env(**extra: str) -> dict[str, str]:
    """This process's environment without what would put chatemg (or this venv) on a path."""
    drop = ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")
    return {k: v for k, v in os.environ.items() if k not in drop} | extra


@pytest.mark.slow
def test_a_registered_generator_is_served_by_mlflow_models_predict_from_a_fresh_venv(tmp_path):
    """Outside this checkout: a ChatEMG generator trained, registered and crowned here is
    served by ``mlflow models predict`` in a new venv that has only the model's requirements
    (installed through the lock), not chatemg: the model brings its own code."""
    uri = tracking_uri(tmp_path)
    client = MlflowClient(tracking_uri=uri)
    experiment = client.create_experiment("fresh", artifact_location=str(tmp_path / "artifacts"))
    config = OmegaConf.to_container(group_option("generator", "chatemg_tiny"), resolve=True)
    config["model"]["block_size"] = 64
    config["train"] |= {"max_steps": 4, "val_every_steps": 2, "batch_size": 4}
    store = GeneratorStore(tmp_path / "store")
    run = register(uri, experiment, store, instantiate(config), config, "chatemg_tiny", "condition")
    client.log_metric(run, "energy/open", 1.0)
    assert models_main(["--tracking-uri", uri, "champion"]) == 0
    model_uri = f"models:/{ROLE}@champion"

    def artifact(name: str) -> Path:
        return download(uri, f"{model_uri}/{name}", tmp_path)

    venv = tmp_path / "fresh"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, env=fresh_env())
    python = str(venv / "bin" / "python")
    started = time.monotonic()
    pip = subprocess.run(
        [python, "-m", "pip", "install", "--quiet", "--no-compile", "-r",
         str(artifact("requirements.txt")), "-c", str(ROOT / "constraints.txt")],
        capture_output=True, text=True, env=fresh_env(), cwd=tmp_path, timeout=1200,
    )  # fmt: skip
    assert pip.returncode == 0, pip.stderr[-3000:]
    print(f"pip install of the model's requirements: {time.monotonic() - started:.0f} s")
    missing = subprocess.run(
        [python, "-c", "import chatemg"], capture_output=True, text=True, env=fresh_env(),
        cwd=tmp_path,
    )  # fmt: skip
    assert missing.returncode == 1 and "No module named 'chatemg'" in missing.stderr

    served = subprocess.run(
        [str(venv / "bin" / "mlflow"), "models", "predict", "-m", model_uri,
         "-i", str(artifact("serving_input_example.json")), "-t", "json",
         "-o", str(tmp_path / "out.json"), "--env-manager", "local"],
        capture_output=True, text=True, cwd=tmp_path, timeout=600,
        env=fresh_env(MLFLOW_TRACKING_URI=uri, MLFLOW_ENABLE_ARTIFACTS_PROGRESS_BAR="false",
                      PATH=f"{venv / 'bin'}{os.pathsep}{os.environ['PATH']}"),
    )  # fmt: skip
    assert served.returncode == 0, served.stderr[-3000:]
    windows = np.array(json.loads((tmp_path / "out.json").read_text())["predictions"])
    prompts = example_windows(EXAMPLE_PROMPTS, EXAMPLE_PROMPT_LENGTH, [Intent.OPEN])
    assert windows.shape == (EXAMPLE_PROMPTS, 64, 8)  # the default length: the model's context
    np.testing.assert_array_equal(windows[:, :EXAMPLE_PROMPT_LENGTH], prompts)
    assert windows.min() >= 0 and windows.max() <= 999
    (entry,) = [p for p in store.root.iterdir() if (p / "meta.json").is_file()]
    np.testing.assert_array_equal(windows, complete_prompts(load_entry(entry), prompts, 64))
