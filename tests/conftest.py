"""Fixtures that build small datasets in each dataset's original layout.

Real recordings are never copied into the project, so readers are tested on files these
fixtures write; tests of the shared public data run only where ``CHATEMG_DATA_DIR`` is set.
"""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path
from typing import TYPE_CHECKING

import pytest
from filelock import FileLock

if TYPE_CHECKING:
    from builders import BenchResult

# Only light imports at the top: under pytest-xdist the controller loads this file too, and
# importing torch, Lightning and MLflow there (~9 s, builders' imports) delays starting the
# workers, which import them anyway. The fixtures import what they use.
if os.environ.get("PYTEST_XDIST_WORKER"):
    import torch
    from threadpoolctl import threadpool_limits

    # one thread per xdist worker: two workers share the two cores. torch's, and also BLAS's
    # and OpenMP's (LDA's SVD, the forests): two threads per worker oversubscribe the cores,
    # and OpenBLAS's spinning threads then make an LDA fit several times slower. The
    # variables reach the processes a test starts and any library loaded later.
    torch.set_num_threads(1)
    threadpool_limits(1)
    for variable in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(variable, "1")


@pytest.fixture
def myoarmband_root(tmp_path: Path) -> Path:
    """Two subjects x two blocks x 2 cycles in the Myo Armband layout (all 7 gestures)."""
    from chatemg.intents import Intent

    from builders import raw_myo

    root = tmp_path / "MyoArmbandDataset"
    intent_of = {0: Intent.RELAX, 6: Intent.OPEN, 5: Intent.CLOSE}
    for s, subject in enumerate(("Female0", "Male0")):
        for b, block in enumerate(("training0", "Test0")):
            folder = root / "EvaluationDataset" / subject / block
            folder.mkdir(parents=True)
            for i in range(14):
                raw = raw_myo(1000, intent_of.get(i % 7, Intent.OPEN), seed=100 * s + 10 * b + i)
                raw.astype("<i2").tofile(folder / f"classe_{i}.dat")
        (root / "EvaluationDataset" / subject / "experiment.csv").write_text("age\n30\n")
    return root


@pytest.fixture
def ciil_root(tmp_path: Path) -> Path:
    """Two subjects: ``training`` with 3 reps, ``trial_1`` with 2 reps, 5 classes, 600 rows."""
    import numpy as np

    from chatemg.intents import Intent

    from builders import raw_myo

    root = tmp_path / "CIILData" / "ElectrodeShift"
    intent_of = {2: Intent.RELAX, 1: Intent.OPEN, 0: Intent.CLOSE}
    for s in range(2):
        for folder, reps in (("training", 3), ("trial_1", 2)):
            path = root / f"subject{s}" / folder
            path.mkdir(parents=True)
            for rep in range(reps):
                for klass in range(5):
                    raw = raw_myo(600, intent_of.get(klass, Intent.OPEN), seed=s * 97 + rep * 5)
                    np.savetxt(path / f"R_{rep}_C_{klass}.csv", raw, fmt="%d", delimiter=",")
            (path / "metadata.json").write_text("{}")
    return root


@pytest.fixture
def csv_root(tmp_path: Path) -> Path:
    """A lab's folder of authors'-format CSVs: two patients, one recording each (3 motions)."""
    from builders import envelope_for, protocol_labels, write_authors_csv

    root = tmp_path / "patients"
    labels = protocol_labels()
    for p, patient in enumerate(("P01", "P02")):
        write_authors_csv(root / patient / "rec1.csv", labels, envelope_for(labels, seed=p))
    return root


@pytest.fixture
def shared_data() -> Path:
    """The shared public recordings, or a skip where ``CHATEMG_DATA_DIR`` is unset."""
    value = os.environ.get("CHATEMG_DATA_DIR")
    if not value:
        pytest.skip("CHATEMG_DATA_DIR is not set")
    path = Path(value)
    if not path.is_dir():
        pytest.fail(f"CHATEMG_DATA_DIR={value} is not a folder")
    return path


@pytest.hookimpl(tryfirst=True)  # before ``-m`` deselects by the markers added here
def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """A test that reads the smoke sweep is slow-marked: the sweep is a 16-job multirun, a
    minute of one worker, so it is the default suite's end-to-end test no longer but the slow
    suite's, which CI also runs (``make test-slow``); the default suite keeps its assertions
    at the unit level (the report from runs logged by the app's own code, one job of the app,
    a corrupt store entry retrained). Its tests share one xdist worker (``--dist loadgroup``)
    where a run spreads them (``make test-all -n 2``), so no worker waits on the sweep's lock,
    and the sweep's scores stay in the process that reruns its synthetic job
    (:func:`~builders.pooled_scores_once`).

    So is a test of the shared public recordings (marker ``realdata``): each reads a whole
    dataset (54 or 105 recordings, 2-5 s), and the readers, layouts and scenarios they check
    are the default suite's on the fixtures' small copies of each layout."""
    for item in items:
        if "smoke_sweep" in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.slow)
            item.add_marker(pytest.mark.xdist_group("smoke_sweep"))
        if item.get_closest_marker("realdata"):
            item.add_marker(pytest.mark.slow)


@pytest.fixture(scope="session", autouse=True)
def packaged_configs_parsed_once():
    """Hydra parses each packaged YAML file again at every composition (~20 ms for bench.yaml,
    a quarter of a composition's time), and the suite composes hundreds of times: an app job,
    each config test, each run a report test logs. While the tests run, each file's parse is
    kept and every composition gets its own deep copy (~6x cheaper than parsing), so Hydra
    composes from exactly what it would have read. Only the packaged configs (``pkg://``); a
    test's own config folder (a ``file://`` source, test_extension's) is read every time."""
    import copy

    from hydra._internal.core_plugins.importlib_resources_config_source import (
        ImportlibResourcesConfigSource as Packaged,
    )

    read = Packaged.load_config
    parsed: dict[tuple[str, str, str], object] = {}

    def load_config(self, config_path: str):
        key = (self.provider, self.path, config_path)
        if key not in parsed:
            parsed[key] = read(self, config_path)
        return copy.deepcopy(parsed[key])

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(Packaged, "load_config", load_config)
        yield


@pytest.fixture(scope="session", autouse=True)
def share_the_tracking_template(tmp_path_factory, worker_id) -> None:
    """The run's xdist workers copy one migrated MLflow database (builders.tracking_uri), made
    by the first to need one, rather than each migrating its own."""
    import builders

    base = tmp_path_factory.getbasetemp()
    builders.TEMPLATE_FOLDER = base if worker_id == "master" else base.parent


@pytest.fixture(scope="session")
def smoke_sweep(tmp_path_factory, worker_id) -> tuple[Path, BenchResult]:
    """The smoke experiment, run once per test session in-process: (its folder, its result).

    Every test that needs finished runs, trained generators or a report reads this one sweep
    (and must not change its store). Under pytest-xdist the first worker to ask runs it and the
    others wait on a file lock and read the same folder and result.
    """
    from builders import BenchResult, bench, pooled_scores_once

    base = tmp_path_factory.getbasetemp()
    root = base if worker_id == "master" else base.parent
    folder, done = root / "smoke", root / "smoke.json"
    with FileLock(root / "smoke.lock"):
        if not done.is_file():
            folder.mkdir(exist_ok=True)
            with pooled_scores_once():
                result = bench(folder, "experiment=smoke")
            done.write_text(json.dumps(dataclasses.asdict(result)))
    return folder, BenchResult(**json.loads(done.read_text()))


@pytest.fixture
def chatemg_data(capsys):
    """``chatemg-data ARGS`` in this process (its ``main``, as the entry point calls it): its
    exit status, stdout and stderr. test_cli_data checks the same once as the real process."""
    import subprocess

    from chatemg.cli.data import main

    def run(*args: str) -> subprocess.CompletedProcess:
        code = main(list(args))
        out, err = capsys.readouterr()
        return subprocess.CompletedProcess(args, code, out, err)

    return run


@pytest.fixture
def few_discriminative_trees(monkeypatch):
    """Discriminative scores by forests of 5 trees, not 50, for a test of a cell that scores
    its pool (5-fold forests per intent and set: most of such a test's time) and reads nothing
    of the score beyond its presence. test_generator_discriminative tests the score itself."""
    from chatemg.generators.scoring import discriminative

    monkeypatch.setattr(discriminative, "TREES", 5)


@pytest.fixture
def one_thread():
    """Shared 2-core machines: BLAS and torch threads oversubscribe and slow down ~10x."""
    import torch
    from threadpoolctl import threadpool_limits

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    with threadpool_limits(1):
        yield
    torch.set_num_threads(threads)


@pytest.fixture(scope="module")
def one_torch_thread_per_module():
    """A module of tiny models on a shared 2-core machine: a second intra-op thread only waits
    for the core another process holds (~10x slower). Set once for the module (the per-test
    ``one_thread`` costs a threadpool switch per test), the count restored after it."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)
