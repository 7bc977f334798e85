"""fit_or_load trains once, reloads after, and retrains over a corrupt entry."""

import json
import os
import threading
import time
from dataclasses import replace

import numpy as np
import pandas as pd
import pytest

from chatemg.bench.cell import run_cell
from chatemg.bench.methods import SyntheticMethod
from chatemg.bench.spec import CellSpec, GeneratorSide
from chatemg.classifiers.linear import LDAClassifier
from chatemg.data.datasets import read_dataset
from chatemg.generators.interface import TrainedGenerator
from chatemg.intents import Intent
from chatemg.protocol.dataset_scenarios import scenario_for
from chatemg.protocol.scenarios import make_folds
from chatemg.zoo.reuse import fit_or_load, reuse_key
from chatemg.zoo.store import GeneratorStore, StoreBusy


class CountingGenerator(TrainedGenerator):
    """Learns the chunks' mean; counts how often it was really trained."""

    fits = 0

    def __init__(self, offset: float = 0.0) -> None:
        self.offset, self.mean = offset, None

    def settings(self):
        return {"offset": self.offset}

    def fit(self, chunks, seed, logger=False, checkpoint_dir=None):
        CountingGenerator.fits += 1
        self.mean = float(np.mean(np.concatenate(chunks))) + self.offset

    def complete(self, windows, prompt_length, seed):
        out = windows.copy()
        out[:, prompt_length:] = round(self.mean)
        return out

    def save(self, directory):
        (directory / "mean.json").write_text(json.dumps(self.mean))

    def load(self, directory):
        self.mean = json.loads((directory / "mean.json").read_text())


@pytest.fixture
def chunks():
    return [np.full((300, 8), 40, dtype=np.int16), np.full((300, 8), 60, dtype=np.int16)]


def test_trains_once_then_loads(tmp_path, chunks):
    store, CountingGenerator.fits = GeneratorStore(tmp_path), 0
    first = CountingGenerator()
    assert fit_or_load(first, chunks, Intent.OPEN, 0, store) is False
    second = CountingGenerator()
    assert fit_or_load(second, chunks, Intent.OPEN, 0, store) is True
    assert CountingGenerator.fits == 1 and second.mean == first.mean == 50.0
    # another intent, seed or setting is another model
    assert fit_or_load(CountingGenerator(), chunks, Intent.CLOSE, 0, store) is False
    assert fit_or_load(CountingGenerator(), chunks, Intent.OPEN, 1, store) is False
    assert fit_or_load(CountingGenerator(offset=1), chunks, Intent.OPEN, 0, store) is False
    assert CountingGenerator.fits == 4


def test_corrupt_entry_is_retrained_with_a_warning(tmp_path, chunks):
    store = GeneratorStore(tmp_path)
    fit_or_load(CountingGenerator(), chunks, Intent.OPEN, 0, store)
    key = reuse_key(CountingGenerator(), chunks, Intent.OPEN, 0)
    (store.get(key) / "mean.json").write_text("{not json")
    CountingGenerator.fits = 0
    generator = CountingGenerator()
    with pytest.warns(RuntimeWarning, match="unreadable"):
        assert fit_or_load(generator, chunks, Intent.OPEN, 0, store) is False
    assert CountingGenerator.fits == 1 and generator.mean == 50.0
    assert fit_or_load(CountingGenerator(), chunks, Intent.OPEN, 0, store) is True


def test_without_a_store_it_just_fits(chunks):
    CountingGenerator.fits = 0
    assert fit_or_load(CountingGenerator(), chunks, Intent.OPEN, 0, None) is False
    assert CountingGenerator.fits == 1


@pytest.mark.slow
def test_a_shared_pool_trains_once_for_every_fold_and_the_next_experiment_reuses_it(tmp_path):
    recordings = read_dataset("simulated", n_subjects=3, recordings_per_condition=1)
    subject = scenario_for("simulated", "subject", held_out_subjects=("S1", "S2"))
    folds = make_folds(recordings, replace(subject, max_infer_per_subject=1))
    store = GeneratorStore(tmp_path)
    spec = CellSpec(SyntheticMethod, n_synthetic=5, nrmse_windows=4, nrmse_recordings=1,
                    quality_samples=2)  # fmt: skip
    side = GeneratorSide(CountingGenerator, store)
    CountingGenerator.fits = 0
    first = run_cell(recordings, folds, spec, LDAClassifier, side)
    assert (first.generators_trained, first.generators_reused) == (3, 3)
    again = run_cell(recordings, folds, spec, LDAClassifier, side)
    assert (again.generators_trained, again.generators_reused) == (0, 6)
    assert CountingGenerator.fits == 3


class SlowCountingGenerator(CountingGenerator):
    """Trains for 0.3 s, so that a second job asks while the first trains."""

    def fit(self, chunks, seed, logger=False, checkpoint_dir=None):
        time.sleep(0.3)
        super().fit(chunks, seed, logger, checkpoint_dir)


@pytest.mark.slow
def test_two_jobs_of_one_scenario_share_its_training_and_get_the_numbers_of_one_alone(tmp_path):
    recordings = read_dataset("simulated", n_subjects=2, recordings_per_condition=1)
    session = scenario_for("simulated", "session", max_infer_per_subject=1)
    folds = make_folds(recordings, session)
    spec = CellSpec(SyntheticMethod, n_synthetic=5, nrmse_windows=4, nrmse_recordings=1,
                    quality_samples=2)  # fmt: skip
    alone = run_cell(recordings, folds, spec, LDAClassifier, GeneratorSide(SlowCountingGenerator))
    store, results = GeneratorStore(tmp_path / "shared"), [None, None]
    start = threading.Barrier(2)

    def job(slot: int) -> None:
        start.wait()
        results[slot] = run_cell(
            recordings, folds, spec, LDAClassifier, GeneratorSide(SlowCountingGenerator, store)
        )

    CountingGenerator.fits = 0
    threads = [threading.Thread(target=job, args=(slot,)) for slot in (0, 1)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join(timeout=120)
    assert CountingGenerator.fits == 3  # each intent's model once
    assert sorted(r.generators_trained for r in results) == [1, 2]  # neither waited idle
    for result in results:
        pd.testing.assert_frame_equal(result.recordings, alone.recordings)
        assert result.quality.keys() == alone.quality.keys()
        assert result.discrimination == alone.discrimination


def test_the_stores_log_says_who_trained_who_found_it_busy_and_who_loaded(tmp_path, chunks):
    store = GeneratorStore(tmp_path)
    key = reuse_key(CountingGenerator(), chunks, Intent.OPEN, 0)
    other_job = GeneratorStore(tmp_path)
    with other_job.training_lock(key), pytest.raises(StoreBusy):  # it is training the model
        fit_or_load(CountingGenerator(), chunks, Intent.OPEN, 0, store.without_waiting())
    fit_or_load(CountingGenerator(), chunks, Intent.OPEN, 0, store)
    fit_or_load(CountingGenerator(), chunks, Intent.OPEN, 0, store)
    log = store.log()
    assert [line["event"] for line in log] == ["busy", "training", "trained", "loaded"]
    assert {line["key"] for line in log} == {key}
    assert log[1]["checkpoint"] is False  # nothing to resume
    assert log[2]["steps"] is None  # CountingGenerator keeps no training result
    assert all(line["job"] == f"pid {os.getpid()}" and line["waited_s"] >= 0 for line in log[1::2])


def test_a_line_of_the_stores_log_cut_short_is_left_out(tmp_path, monkeypatch):
    monkeypatch.setenv("SLURM_ARRAY_JOB_ID", "7")
    monkeypatch.setenv("SLURM_ARRAY_TASK_ID", "3")
    store = GeneratorStore(tmp_path)
    store.note("trained", "k", steps=30)
    with (tmp_path / ".log.jsonl").open("a") as log:
        log.write('{"event": "trai')  # killed mid-write
    (line,) = store.log()
    assert line["job"] == "7_3" and line["steps"] == 30 and line["event"] == "trained"
