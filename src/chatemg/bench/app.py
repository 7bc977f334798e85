"""``chatemg-bench``: the benchmark as a Hydra app; one job = one cell, one MLflow run.

A job composes data, scenario, method, generator and classifier (``chatemg/conf/bench.yaml``),
shapes them into what its cell runs (:mod:`chatemg.bench.job`), runs the cell over every fold
and intent-inferral recording (:mod:`chatemg.bench.cell`) and records the run: its name
(:mod:`chatemg.bench.naming`), its tags (:mod:`chatemg.bench.tags`), the flattened config as
params, the data it read, and what the cell measured (:mod:`chatemg.bench.results`). A job
that fails ends its run FAILED with the error as a tag; in a sweep the other jobs go on.
"""

from __future__ import annotations

import json
import logging
import signal
import sys
import time
from typing import Any

import hydra
import torch
from hydra.core.hydra_config import HydraConfig
from hydra.types import RunMode
from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf

from chatemg.bench.cell import run_cell
from chatemg.bench.figures import cached_tsne
from chatemg.bench.job import cell_spec, classifier_config, generator_config, method_class
from chatemg.bench.naming import job_name
from chatemg.bench.results import log_result
from chatemg.bench.sources import job_data
from chatemg.bench.spec import GeneratorSide, TrainingMethod
from chatemg.bench.tags import job_tags
from chatemg.config import CONFIG_PATH
from chatemg.errors import ChatEMGError
from chatemg.protocol.scenarios import make_folds
from chatemg.provenance import package_version
from chatemg.tracking import CurveLogger, JobRun, flatten, job_run
from chatemg.zoo import GeneratorStore, ModelRegistry

log = logging.getLogger(__name__)  # Hydra sends it to the console and to each job's log file


def run_job(cfg: DictConfig) -> float | None:
    """One benchmark cell, tracked; returns its mean accuracy (None if it failed in a sweep)."""
    hydra_cfg = HydraConfig.get()
    choices = hydra_cfg.runtime.choices
    name = job_name(cfg, choices)
    multirun = hydra_cfg.mode == RunMode.MULTIRUN
    try:
        tags = job_tags(cfg, choices, list(hydra_cfg.overrides.task))
    except ChatEMGError as exc:
        return _failed(name, exc, multirun)
    log.info("[start] %s", name)
    started = time.perf_counter()
    try:
        with job_run(cfg.tracking.uri, cfg.tracking.experiment, name, tags) as run:
            accuracy = _run_tracked(cfg, method_class(cfg), run, name)
    except Exception as exc:
        return _failed(name, exc, multirun)
    log.info("[done] %s: accuracy %.3f (%.0f s)", name, accuracy, time.perf_counter() - started)
    return accuracy


def _failed(name: str, exc: Exception, multirun: bool) -> None:
    """Report a failed job in one line; in a single run, exit (2 for bad input)."""
    message = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
    print(f"[failed] {name}: {message}", file=sys.stderr, flush=True)
    if multirun:
        return None  # the sweep goes on; its end counts the FAILED runs
    if isinstance(exc, ChatEMGError):
        raise SystemExit(2) from None
    raise exc


def _run_tracked(cfg: DictConfig, method: type[TrainingMethod], run: JobRun, name: str) -> float:
    if cfg.trainer.threads:
        torch.set_num_threads(int(cfg.trainer.threads))
    container = OmegaConf.to_container(cfg, resolve=True)
    run.log_params(flatten(container))
    run.log_text(OmegaConf.to_yaml(cfg, resolve=True), "config/config.yaml")
    run.log_text("\n".join(HydraConfig.get().overrides.task) + "\n", "config/overrides.txt")
    data = job_data(cfg)
    recordings = data.recordings
    run.set_tags({"simulated": str(recordings.simulated).lower()})
    folds = make_folds(recordings, data.scenario)
    run.log_datasets(data.datasets(folds, method.reads_pool))
    spec = cell_spec(cfg, method)
    generator_cfg = generator_config(cfg)
    classifier_cfg = classifier_config(cfg)
    store = GeneratorStore(cfg.store)

    def make_generator() -> Any:
        return instantiate(generator_cfg)

    generators = GeneratorSide(
        make=make_generator,
        store=store,
        config=OmegaConf.to_container(generator_cfg, resolve=True),
        remote=ModelRegistry(
            cfg.tracking.uri, run.run_id, data.dataset, HydraConfig.get().runtime.choices.generator
        ),
        logger=lambda prefix: CurveLogger(run, prefix),
    )
    result = run_cell(
        recordings,
        folds,
        spec,
        make_classifier=lambda: instantiate(classifier_cfg),
        generators=generators,  # what the synthetic method trains or loads; others ignore it
        progress=lambda line: log.info("  %s %s", name, line),
    )
    if result.generator_keys:  # what chatemg-adapt --run-id loads from the store
        run.set_tags({"generators": json.dumps(result.generator_keys)})
    embed = cached_tsne(store, cfg.seed, int(cfg.tsne_max_iter))
    return log_result(run, result, spec, name, embed)


@hydra.main(version_base="1.3", config_path=CONFIG_PATH, config_name="bench")
def bench(cfg: DictConfig) -> float | None:
    return run_job(cfg)


class Terminated(BaseException):
    """SIGTERM (a scheduler's time limit, ``kill``): the job's run ends FAILED, then we exit."""


def _terminate(signum: int, frame: object) -> None:
    raise Terminated(f"terminated by signal {signal.Signals(signum).name}")


def main() -> None:
    """``chatemg-bench``: Hydra's app, with ``--version`` answered before Hydra parses, and
    Ctrl-C as one line and exit status 130 (the interrupted job's run has ended FAILED)."""
    if "--version" in sys.argv[1:]:
        print(f"chatemg-bench {package_version()}")
        return
    signal.signal(signal.SIGTERM, _terminate)
    try:
        bench()
    except KeyboardInterrupt:
        print("chatemg-bench: interrupted", file=sys.stderr)
        sys.exit(130)


if __name__ == "__main__":
    main()
