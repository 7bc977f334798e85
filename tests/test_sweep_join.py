"""``CHATEMG_JOIN_SWEEP``: a second multirun tags its jobs with an earlier sweep's id, so one
report holds both; an id the experiment has no runs of is refused, not silently started."""

import re

import mlflow
import pytest

from chatemg.bench.callbacks import JOIN_ENV, multirun_sweep_id
from chatemg.errors import ChatEMGError
from chatemg.tracking import ensure_experiment

from builders import tracking_uri


@pytest.fixture
def uri(tmp_path):
    uri = tracking_uri(tmp_path)
    ensure_experiment(uri, "chatemg")
    return uri


def test_without_a_join_each_multirun_gets_a_new_sweep_id(uri, monkeypatch):
    monkeypatch.delenv(JOIN_ENV, raising=False)
    first, second = multirun_sweep_id(uri, "chatemg"), multirun_sweep_id(uri, "chatemg")
    assert first != second and re.fullmatch(r"\d{8}-\d{6}-[0-9a-f]{6}", first)


def test_a_join_reuses_a_sweep_the_experiment_has_runs_of(uri, monkeypatch):
    client = mlflow.MlflowClient(tracking_uri=uri)
    experiment = client.get_experiment_by_name("chatemg").experiment_id
    client.create_run(experiment, tags={"sweep_id": "20261218-000000-abcdef"})
    monkeypatch.setenv(JOIN_ENV, "20261218-000000-abcdef")
    assert multirun_sweep_id(uri, "chatemg") == "20261218-000000-abcdef"


@pytest.mark.parametrize("joined", ["20261218-000000-000000", "x' OR '1'='1"])
def test_a_join_of_a_sweep_with_no_runs_is_refused_in_one_line(uri, monkeypatch, joined):
    monkeypatch.setenv(JOIN_ENV, joined)
    with pytest.raises(ChatEMGError, match=f"{JOIN_ENV}=.*has no such sweep"):
        multirun_sweep_id(uri, "chatemg")
