"""Writers of small recordings in each dataset's original layout, shared by the tests."""

from __future__ import annotations

import contextlib
import functools
import hashlib
import importlib.util
import io
import logging
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import time
import urllib.request
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import TypeVar

import numpy as np
import pandas as pd
import torch
from omegaconf import DictConfig, OmegaConf

from chatemg.classifiers import (
    FeatureLDAClassifier,
    IntentClassifier,
    LDAClassifier,
    RandomForestIntentClassifier,
    TransformerClassifier,
)
from chatemg.config import compose_job
from chatemg.generators import ChatEMG, preset
from chatemg.intents import Intent
from chatemg.session.bundle import Bundle
from chatemg.session.controller import DIRECT, Controller
from chatemg.synthesis.quality import DiscriminativePool

RATE = 100
#: Overrides that make a synthetic test job cheap without skipping a stage: 64-step windows,
#: prompts and training contexts (a tiny model's training at 256 steps dominates a test job).
SHORT_WINDOWS = ("window.length=64", "prompt_length=38")
#: The smoke sweep's synthetic LDA job on its own: a test that runs it beside a copy of the
#: shared smoke sweep's store reuses its generators and synthetic windows (same content keys).
SMOKE_SYNTHETIC_JOB = ("experiment=smoke", "hydra.mode=RUN", "method=synthetic", "classifier=lda")


@functools.cache
def composed(*overrides: str) -> DictConfig:
    """``compose_job(overrides, with_hydra=True)``, once per test process, and read-only.

    A composition takes ~0.3 s, most of it Hydra reading and merging ~16 YAML files, and the
    config tests compose the same configs again and again (every option composes, each
    experiment's budget and sweep, the jobs a report test logs). Read-only, so that no test
    changes what the next one reads: a test that changes one copies it first.
    """
    cfg = compose_job(list(overrides), with_hydra=True)
    OmegaConf.set_readonly(cfg, True)
    return cfg


@functools.cache
def smoke_job_count() -> int:
    """How many jobs the smoke sweep launches, read from its sweeper's grid, so a test that
    counts the sweep's runs follows the experiment when a classifier or method joins it."""
    params = composed("experiment=smoke").hydra.sweeper.params
    count = 1
    for values in params.values():
        count *= len(str(values).split(","))
    return count


def protocol_labels(
    relax_first: float = 4.0, active: float = 5.0, relax: float = 4.5, motions: int = 3
) -> np.ndarray:
    """Cue labels of the authors' protocol: relax, then (open, relax, close, relax) x motions."""
    parts = [np.full(int(relax_first * RATE), Intent.RELAX)]
    for _ in range(motions):
        for intent, seconds in (
            (Intent.OPEN, active),
            (Intent.RELAX, relax),
            (Intent.CLOSE, active),
            (Intent.RELAX, relax),
        ):
            parts.append(np.full(int(seconds * RATE), intent))
    return np.concatenate(parts).astype(int)


def envelope_for(labels: np.ndarray, seed: int = 0) -> np.ndarray:
    """A plausible envelope: low at rest, open on channels 0-3, close on channels 4-7."""
    rng = np.random.default_rng(seed)
    env = rng.integers(10, 30, size=(labels.size, 8))
    env[labels == Intent.OPEN, :4] += 300
    env[labels == Intent.CLOSE, 4:] += 300
    return env


def write_authors_csv(path: Path, labels: np.ndarray, emg: np.ndarray, **extra) -> Path:
    """One recording in the authors' CSV format (docs/method.md section 10)."""
    n = labels.size
    table = pd.DataFrame(
        {
            "gt": labels,
            "time_elapsed": np.arange(n) * 0.01,
            "current_time": 20240101120000000 + np.arange(n) * 10,
            "current_task": "",
            **{f"emg{c}": emg[:, c] for c in range(emg.shape[1])},
            **extra,
        }
    )
    path.parent.mkdir(parents=True, exist_ok=True)
    table.to_csv(path)
    return path


def raw_myo(n: int, intent: Intent, seed: int) -> np.ndarray:
    """Raw int8-range samples whose amplitude depends on the intent."""
    rng = np.random.default_rng(seed)
    scale = {Intent.RELAX: 2.0, Intent.OPEN: 25.0, Intent.CLOSE: 18.0}[intent]
    return np.clip(np.rint(rng.normal(0, scale, size=(n, 8))), -128, 127).astype(np.int16)


#: Where the test run's template database is made: the folder its xdist workers share
#: (conftest.share_the_tracking_template), or a folder of this process's own.
TEMPLATE_FOLDER: Path | None = None


@functools.cache
def _migrated_tracking_db() -> Path:
    """An empty MLflow SQLite database with its schema made, once per test run.

    Creating the schema (MLflow's migrations) takes ~2.5 s; a test's own database starts as a
    copy of this one, which MLflow then finds up to date. The first worker to ask makes it,
    under a lock, and the others copy the same file.
    """
    from filelock import FileLock
    from mlflow.tracking import MlflowClient

    folder = TEMPLATE_FOLDER or Path(tempfile.mkdtemp(prefix="chatemg-tests-"))
    path = folder / "tracking-template.db"
    with FileLock(folder / "tracking-template.lock"):
        if not path.exists():
            part = folder / "tracking-template.part.db"  # no worker copies a half-made one
            MlflowClient(tracking_uri=f"sqlite:///{part}").search_experiments()
            part.rename(path)
    return path


def tracking_uri(folder: Path, name: str = "m.db") -> str:
    """The SQLite tracking URI of a test's own database ``folder/name`` (made if missing)."""
    path = Path(folder) / name
    if not path.exists():
        path.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(_migrated_tracking_db(), path)
    return f"sqlite:///{path}"


def bench_env(folder: Path, env: dict[str, str] | None = None) -> dict[str, str]:
    """The variables a test's ``chatemg-bench`` sees: its own SQLite and store in ``folder``."""
    return {
        "MLFLOW_TRACKING_URI": tracking_uri(folder),
        "CHATEMG_STORE": str(folder / "store"),
        **(env or {}),
    }


def run_bench(
    folder: Path, *args: str, timeout: int = 600, env: dict[str, str] | None = None
) -> subprocess.CompletedProcess:
    """``chatemg-bench`` in a subprocess (the command's real exit path) run in ``folder``.

    For contract tests of what a user's shell sees (exit status, one line, no traceback) and
    for tests that kill or time the process; every other test runs the app in-process.
    """
    full = {**os.environ, **bench_env(folder, env)}
    full.pop("CHATEMG_SWEEP_ID", None)
    full.pop("CHATEMG_PARENT_RUN_ID", None)
    return subprocess.run(
        [sys.executable, "-m", "chatemg.bench.app", *args],
        cwd=folder, env=full, capture_output=True, text=True, timeout=timeout,
    )  # fmt: skip


@dataclass(frozen=True)
class BenchResult:
    """What an in-process ``chatemg-bench`` left: exit status and its console output."""

    returncode: int
    stdout: str
    stderr: str


def bench(folder: Path, *args: str, env: dict[str, str] | None = None) -> BenchResult:
    """``chatemg-bench`` in this process, through Hydra's real entry point, run in ``folder``.

    The same path as the command (config composition, callbacks, the multirun's report) without
    a new interpreter importing torch, Lightning, MLflow and Hydra again. The working folder,
    environment, torch threads and Hydra's global state are restored afterwards.
    """
    from hydra.core.global_hydra import GlobalHydra

    from chatemg.bench import app

    saved_env, saved_cwd, saved_argv = dict(os.environ), Path.cwd(), sys.argv
    threads = torch.get_num_threads()
    out, err = io.StringIO(), io.StringIO()
    GlobalHydra.instance().clear()
    os.environ.update(bench_env(folder, env))
    os.environ.pop("CHATEMG_SWEEP_ID", None)
    os.environ.pop("CHATEMG_PARENT_RUN_ID", None)
    os.chdir(folder)
    sys.argv = ["chatemg-bench", *args]
    code = 0
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            app.bench()
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else 1
    finally:
        sys.argv = saved_argv
        os.chdir(saved_cwd)
        os.environ.clear()
        os.environ.update(saved_env)
        torch.set_num_threads(threads)
        GlobalHydra.instance().clear()
        logging.getLogger().handlers.clear()  # Hydra's job handlers wrote to our buffers
    return BenchResult(code, out.getvalue(), err.getvalue())


#: Discriminative scores by a digest of their pool and seed (:func:`pooled_scores_once`).
_POOLED_SCORES: dict[str, object] = {}


@contextlib.contextmanager
def pooled_scores_once() -> Iterator[None]:
    """In the block, each distinct pool of windows has its discriminative scores computed once
    per test process (:data:`_POOLED_SCORES`), and read back after.

    The smoke sweep's synthetic jobs (one per classifier) pool the same windows (the same
    generators, synthetic draws and seeds: the classifier does not enter), as does a rerun of
    its synthetic job on a copy of its store; their scores (5-fold forests, a third of the
    sweep's time) are a function of the pool and the seed alone, so the first job's serve the
    others. Every metric stays what the job computes on its own (the slow
    test_same_config_and_seed_give_identical_metrics runs the job outside the block and checks
    it).
    """
    scored = _POOLED_SCORES
    compute = DiscriminativePool.scores

    def scores(pool: DiscriminativePool, seed: int):
        digest = hashlib.blake2b(repr((pool.length, pool.prompt_length, seed)).encode())
        for intent, sets in sorted(pool.windows.items()):
            for name, windows in sorted(sets.items()):
                for x in windows:
                    digest.update(repr((intent, name, x.shape, x.dtype.str)).encode())
                    digest.update(np.ascontiguousarray(x).tobytes())
        key = digest.hexdigest()
        if key not in scored:
            scored[key] = compute(pool, seed)
        return scored[key]

    DiscriminativePool.scores = scores
    try:
        yield
    finally:
        DiscriminativePool.scores = compute


def wait_for(
    condition: Callable[[], bool],
    what: str,
    process: subprocess.Popen,
    log: Path,
    timeout: float = 300,
) -> None:
    """Poll ``condition`` until it holds, for a test that acts once another process reached a
    state; fail naming ``what``, with the end of the process's ``log``, when the process ends
    first or ``timeout`` seconds pass.

    A fixed sleep is either too short on a loaded machine or wastes time on an idle one.
    """
    deadline = time.monotonic() + timeout
    while not condition():
        problem = f"the process exited ({process.returncode})" if process.poll() is not None else ""
        if not problem and time.monotonic() > deadline:
            problem = f"timed out after {timeout:.0f} s"
        if problem:
            raise AssertionError(f"waiting for {what}: {problem}\n{log.read_text()[-2000:]}")
        time.sleep(0.2)


def free_port() -> int:
    """A TCP port on 127.0.0.1 nothing listens on (for servers the tests start or miss)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextlib.contextmanager
def mlflow_server(folder: Path) -> Iterator[str]:
    """A real ``mlflow server`` on the loopback, proxying artifacts into ``folder/artifacts``
    (clients need no shared file system): its URI, for the block."""
    port = free_port()
    server = subprocess.Popen(
        [sys.executable, "-m", "mlflow", "server", "--host", "127.0.0.1", "--port", str(port),
         "--backend-store-uri", f"sqlite:///{folder}/server.db",
         "--artifacts-destination", str(folder / "artifacts"), "--workers", "1"],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
    )  # fmt: skip
    uri = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 120
        while True:
            try:
                urllib.request.urlopen(f"{uri}/health", timeout=2).close()
                break
            except OSError:
                if server.poll() is not None or time.monotonic() > deadline:
                    raise RuntimeError(server.stderr.read().decode()[-2000:]) from None
                time.sleep(0.5)
        yield uri
    finally:
        server.terminate()
        server.wait(timeout=30)


# ---- classifiers ----------------------------------------------------------------------------
def make_windows(
    n: int, length: int = 32, seed: int = 0, shift: int = 0, noise: float = 60.0
) -> tuple[np.ndarray, np.ndarray]:
    """Separable windows: relax low everywhere, open high on channels 0-3, close on 4-7.

    ``shift`` rotates the electrodes (an electrode shift: the class means move).
    """
    rng = np.random.default_rng(seed)
    y = rng.integers(0, 3, n)
    level = np.full((n, 8), 80.0)
    level[y == 1, :4] = 500
    level[y == 2, 4:] = 500
    level = np.roll(level, shift, axis=1)
    x = level[:, None, :] + rng.normal(0, noise, (n, length, 8))
    return np.clip(np.rint(x), 0, 999).astype(np.int16), y.astype(np.int8)


def tiny_transformer(**kwargs) -> TransformerClassifier:
    settings = dict(d_model=16, ffn_hidden=32, mlp_hidden=32, batch_size=32, max_epochs=15)
    return TransformerClassifier(**(settings | kwargs))


def small_forest(**kwargs) -> RandomForestIntentClassifier:
    return RandomForestIntentClassifier(**({"n_estimators": 20, "adapt_trees": 20} | kwargs))


CLASSIFIERS: dict[str, Callable[..., IntentClassifier]] = {
    "lda": LDAClassifier,
    "lda_shrinkage": lambda **kw: LDAClassifier(shrinkage="auto", **kw),
    "lda_features": lambda **kw: FeatureLDAClassifier(shrinkage="auto", **kw),
    "rf": small_forest,
    "transformer": tiny_transformer,
}


def load_benchmark(name: str) -> ModuleType:
    """``benchmarks/<name>.py`` as a module (the scripts are not part of the package), entered
    in ``sys.modules`` first: a dataclass defined there looks its module up."""
    path = Path(__file__).parents[1] / "benchmarks" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(f"benchmark_{name}", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


#: A network :func:`peaked` redraws and hands back (a ChatEMG, a variational one).
Network = TypeVar("Network", bound=torch.nn.Module)


def peaked(model: Network, seed: int = 0) -> Network:
    """Weights redrawn so the logits are peaked (a network's initial ones are near-flat): a
    near-tie draw, which float rounding decides either way, is then rare enough that one seed's
    tokens must agree exactly across decoding steps (eager, compiled, another engine), and
    outputs depend strongly enough on inputs that a wrong step or cache shows."""
    gen = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in model.parameters():
            p.copy_(torch.randn(p.shape, generator=gen, dtype=p.dtype) * 0.3 + (p.dim() == 1))
    return model.eval()


def tiny_peaked() -> ChatEMG:
    """A :func:`peaked` network that compiles (or exports) in seconds: one layer, 16 wide, 24
    positions."""
    return peaked(ChatEMG(preset("chatemg_tiny", n_layer=1, block_size=24)))


def protocol_lda_bundle(controller: Controller = DIRECT) -> tuple[Bundle, np.ndarray, np.ndarray]:
    """An LDA bundle of 64-step windows fitted on 300 seeded windows of the protocol's
    envelope, with that envelope and its labels: a replay scores it on what it learned from."""
    labels = protocol_labels()
    envelope = envelope_for(labels).astype(np.int16)
    starts = np.random.default_rng(0).integers(0, len(labels) - 64, 300)
    x = np.stack([envelope[s : s + 64] for s in starts])
    classifier = LDAClassifier().fit(x, labels[starts + 63])
    return Bundle(classifier, "lda", 64, {}, controller=controller), envelope, labels
