"""``CHATEMG_JOIN_SWEEP``: a second multirun tags its jobs with an earlier sweep's id, so one
report holds both; an id the experiment has no runs of is refused, not silently started. And
the jobs of one sweep, started together, log the same datasets into one store."""

import re

import mlflow
import pytest
from mlflow.entities import Dataset
from mlflow.exceptions import MlflowException
from sqlalchemy.exc import IntegrityError

from chatemg.bench.callbacks import JOIN_ENV, multirun_sweep_id
from chatemg.errors import ChatEMGError
from chatemg.tracking import ensure_experiment, start_run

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


def test_a_job_that_loses_the_race_to_insert_a_dataset_logs_it_on_a_second_try(uri, monkeypatch):
    """Two parallel jobs insert the same dataset row; the second fails on the unique key, then
    finds the row (MLflow's SQL store checks before inserting, without a lock)."""
    run = start_run(uri, "chatemg", "job", {})
    dataset = Dataset("recordings", "d1g3st", "local", "{}")
    real, calls = run.client.log_inputs, []

    def racing(run_id, datasets):
        calls.append(run_id)
        if len(calls) == 1:
            raise IntegrityError("INSERT INTO datasets", {}, Exception("UNIQUE constraint failed"))
        return real(run_id, datasets=datasets)

    monkeypatch.setattr(run.client, "log_inputs", racing)
    run.log_datasets({"training": dataset})
    assert len(calls) == 2
    inputs = run.client.get_run(run.run_id).inputs.dataset_inputs
    assert [i.dataset.digest for i in inputs] == ["d1g3st"]


def test_another_store_error_while_logging_datasets_is_not_retried(uri, monkeypatch):
    run = start_run(uri, "chatemg", "job", {})
    calls = []

    def broken(run_id, datasets):
        calls.append(run_id)
        raise MlflowException("database is locked")

    monkeypatch.setattr(run.client, "log_inputs", broken)
    with pytest.raises(MlflowException, match="locked"):
        run.log_datasets({"training": Dataset("recordings", "d", "local", "{}")})
    assert len(calls) == 1
