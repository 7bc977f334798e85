"""MLflow as its users expect it: sweeps as parent runs, datasets, generators and bundles as
registered models that travel through the tracking server."""

import json
import shutil
import subprocess
import sys

import numpy as np
import pytest
from mlflow.tracking import MlflowClient

from chatemg.cli.models import main as models_main
from chatemg.zoo.registry import KEY_TAG, complete_prompts, entry_meta
from chatemg.zoo.reuse import load_entry
from chatemg.zoo.store import GeneratorStore, StoreIntegrityError

GENERATOR = "chatemg-simulated-condition-all-chatemg_tiny-{}"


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
    assert len(jobs) == 16 and parent.info.status == "FINISHED"
    assert parent.data.metrics["runs_finished"] == 16 and parent.data.metrics["wall_seconds"] > 0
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
