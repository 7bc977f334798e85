"""A benchmark finds a run's stored windows by the sweep it ran in: the keys and the store of
that sweep's synthetic ChatEMG run of the scenario, at the cell's seed."""

import argparse
import json

import pytest
from mlflow.tracking import MlflowClient

from chatemg.bench.methods import SelfMethod
from chatemg.bench.spec import CellSpec
from chatemg.bench.stored import add_store_arguments, stored_from, sweep_generators
from chatemg.protocol.windows import WindowSpec

from builders import tracking_uri

KEYS = {"all": {"relax": "k-relax", "open": "k-open", "close": "k-close"}}


def run(client: MlflowClient, experiment: str, seed: int = 0, **tags: str) -> None:
    made = client.create_run(experiment, tags={
        "sweep_id": "s1", "method": "synthetic", "generator": "chatemg", "scenario": "condition",
        "generators": json.dumps(KEYS), **tags,
    })  # fmt: skip
    client.log_param(made.info.run_id, "seed", str(seed))
    client.log_param(made.info.run_id, "store", "/the/sweeps/store")
    client.set_terminated(made.info.run_id)


@pytest.fixture
def uri(tmp_path) -> str:
    uri = tracking_uri(tmp_path)
    client = MlflowClient(tracking_uri=uri)
    experiment = client.create_experiment("chatemg")
    run(client, experiment, classifier="lda")
    run(client, experiment, classifier="rf")  # another classifier: the same generators
    other = json.dumps({"all": {"relax": "x", "open": "x", "close": "x"}})
    run(client, experiment, seed=1, generators=other)
    run(client, experiment, scenario="subject", generators=other)
    run(client, experiment, ablation_knob="prompt", generators=other)
    run(client, experiment, sweep_id="s2", generators=other)
    return uri


def test_the_sweeps_run_of_the_scenario_at_the_seed_gives_its_keys_and_store(uri):
    assert sweep_generators(uri, "s1", "condition", seed=0) == (KEYS, "/the/sweeps/store")
    with pytest.raises(SystemExit, match="no synthetic chatemg run of scenario session"):
        sweep_generators(uri, "s1", "session", seed=0)


def test_runs_that_name_other_generators_are_refused_with_their_ids(uri):
    client = MlflowClient(tracking_uri=uri)
    other = json.dumps({"all": {"relax": "y", "open": "y", "close": "y"}})
    run(client, client.get_experiment_by_name("chatemg").experiment_id, generators=other)
    with pytest.raises(SystemExit, match="name other generators: use --keys"):
        sweep_generators(uri, "s1", "condition", seed=0)


def test_the_arguments_name_a_sweep_or_keys_and_a_store(uri, tmp_path):
    parser = argparse.ArgumentParser()
    add_store_arguments(parser)
    spec = CellSpec(method=SelfMethod, window=WindowSpec(64, 8), prompt_length=38)
    found = stored_from(parser, parser.parse_args(["--sweep", "s1", "--tracking-uri", uri]), spec,
                        "condition")  # fmt: skip
    assert found.keys == KEYS and str(found.store.root) == "/the/sweeps/store"
    mine = ["--sweep", "s1", "--tracking-uri", uri, "--store", str(tmp_path / "copy")]
    assert stored_from(parser, parser.parse_args(mine), spec, "condition").store.root == (
        tmp_path / "copy"
    )
    assert stored_from(parser, parser.parse_args([]), spec, "condition") is None
    for refused in (["--sweep", "s1", "--keys", "{}"], ["--keys", "{}"]):
        with pytest.raises(SystemExit):
            stored_from(parser, parser.parse_args(refused), spec, "condition")
