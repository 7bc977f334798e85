"""``CHATEMG_JOIN_SWEEP``: a second multirun tags its jobs with an earlier sweep's id, so one
report holds both; an id the experiment has no runs of is refused, not silently started. A
sweep joined by its own command again finds each cell's earlier run (kept if FINISHED, else
resumed). And the jobs of one sweep, started together, log the same datasets into one store."""

import json
import re

import mlflow
import pytest
from mlflow.entities import Dataset
from mlflow.exceptions import MlflowException
from sqlalchemy.exc import IntegrityError

from chatemg.bench.callbacks import JOIN_ENV, cell_attempt, multirun_sweep_id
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


def test_a_cells_attempt_in_a_sweep_is_its_finished_run_else_its_latest(uri):
    overrides = ["experiment=smoke", "classifier=lda", "method=synthetic"]

    def attempt(name, status, sweep="s1", cell=overrides):
        tags = {"sweep_id": sweep, "overrides": json.dumps(cell)}
        run = start_run(uri, "chatemg", name, tags)
        run.end(status)
        return run.run_id

    assert cell_attempt(uri, "chatemg", "s1", "c/synthetic/lda", overrides) is None
    first = attempt("c/synthetic/lda", "FAILED")
    attempt("c/synthetic/lda", "FINISHED", sweep="s2")  # another sweep
    attempt("c/synthetic/lda", "FINISHED", cell=[*overrides, "seed=1"])  # another cell
    attempt("c/self/lda", "FINISHED")
    shuffled = [overrides[2], overrides[0], overrides[1]]  # a job's overrides in any order
    assert cell_attempt(uri, "chatemg", "s1", "c/synthetic/lda", shuffled).info.run_id == first
    second = attempt("c/synthetic/lda", "KILLED")
    assert cell_attempt(uri, "chatemg", "s1", "c/synthetic/lda", overrides).info.run_id == second
    done = attempt("c/synthetic/lda", "FINISHED")
    attempt("c/synthetic/lda", "FAILED")  # started after the finished one: the finished wins
    found = cell_attempt(uri, "chatemg", "s1", "c/synthetic/lda", overrides)
    assert found.info.run_id == done and found.info.status == "FINISHED"


def test_a_resumed_run_keeps_what_it_logged_and_moves_its_error_aside(uri):
    client = mlflow.MlflowClient(tracking_uri=uri)
    run = start_run(uri, "chatemg", "job", {"sweep_id": "s1", "mlflow.parentRunId": "p1"})
    run.log_params({"seed": "0", "store": "/a"})
    client.set_tag(run.run_id, "error", "Terminated: terminated by signal SIGTERM")
    run.end("FAILED")
    again = start_run(uri, "chatemg", "job", {"mlflow.parentRunId": "p2"}, resume=run.run_id)
    assert again.run_id == run.run_id
    assert client.get_run(run.run_id).info.status == "RUNNING"
    again.log_params({"seed": "0", "store": "/b", "n_synthetic": "30"})  # MLflow refuses "/b"
    again.end("FINISHED")
    resumed = client.get_run(run.run_id)
    assert resumed.info.status == "FINISHED"
    assert resumed.data.params == {"seed": "0", "store": "/a", "n_synthetic": "30"}
    tags = resumed.data.tags
    assert tags["attempt"] == "2" and tags["params_changed"] == "store"
    assert tags["mlflow.parentRunId"] == "p2" and "error" not in tags
    assert tags["error_attempt_1"] == "Terminated: terminated by signal SIGTERM"
