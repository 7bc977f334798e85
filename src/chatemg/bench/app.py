"""``chatemg-bench``: the benchmark as a Hydra app; one job = one cell, one MLflow run.

A job composes data, scenario, method, generator and classifier (``chatemg/conf/bench.yaml``), runs
the cell over every fold and intent-inferral recording (:mod:`chatemg.bench.cell`) and records
the run: tags (what the cell is, which sweep, simulated or real, git sha), the flattened config
as params, accuracy metrics per subject, generator NRMSE, the per-recording table and figures.
A job that fails ends its run FAILED with the error as a tag; in a sweep the other jobs go on.
"""

from __future__ import annotations

import json
import logging
import os
import shlex
import signal
import sys
import tempfile
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import hydra
import numpy as np
import torch
from hydra.core.hydra_config import HydraConfig
from hydra.types import RunMode
from hydra.utils import get_class, instantiate
from omegaconf import DictConfig, OmegaConf

from chatemg.bench.callbacks import PARENT_ENV, sweep_id
from chatemg.bench.cell import FELT, CellResult, run_cell
from chatemg.bench.figures import (
    cached_tsne,
    learning_curves_figure,
    samples_figure,
    tsne_figure,
)
from chatemg.bench.sources import dataset_names, dataset_tag, job_data
from chatemg.bench.spec import CellSpec, GeneratorSide, QueryMode, TrainingMethod
from chatemg.config import CONFIG_PATH, DISPLAY, buildable, display_text
from chatemg.errors import ChatEMGError, ConfigError
from chatemg.protocol.scenarios import make_folds
from chatemg.protocol.windows import WindowSpec
from chatemg.provenance import git_sha, package_version
from chatemg.session.controller import Controller
from chatemg.stats import summarize_subjects
from chatemg.synthesis import Quality
from chatemg.tracking import (
    CONTROLS,
    NO_GENERATOR,
    PARENT_TAG,
    QUALITY_METRICS,
    CurveLogger,
    JobRun,
    flatten,
    job_run,
    source_tags,
)
from chatemg.zoo import GeneratorStore, ModelRegistry

log = logging.getLogger(__name__)  # Hydra sends it to the console and to each job's log file
OmegaConf.register_new_resolver("chatemg_sweep_id", sweep_id, replace=True)


def cell_name(scenario: str, method: str, generator: str, classifier: str) -> str:
    """``<scenario>/<method>[<generator>]/<classifier>``; only a method that takes a generator
    names one (``generator`` is ``none`` otherwise)."""
    middle = f"{method}[{generator}]" if generator != NO_GENERATOR else method
    return f"{scenario}/{middle}/{classifier}"


def method_class(cfg: DictConfig) -> type[TrainingMethod]:
    """The class ``conf/method/<name>.yaml`` names as its ``class``; a :class:`ConfigError`
    when it names none, or something that is not a :class:`TrainingMethod`."""
    dotted = cfg.method.get("class")
    try:
        found = get_class(dotted) if dotted else None
    except (ImportError, ValueError) as exc:
        raise ConfigError(f"method {cfg.method.name}: class {dotted!r} not found ({exc})") from None
    if not (isinstance(found, type) and issubclass(found, TrainingMethod)):
        raise ConfigError(
            f"method {cfg.method.name}: 'class' must name a chatemg.bench.spec.TrainingMethod"
            f" subclass, got {dotted!r}"
        )
    return found


def generator_name(cfg: DictConfig, choices: Mapping[str, Any]) -> str:
    """The job's generator option, or ``none`` for a method that takes no generator."""
    takes = bool(cfg.method.get("takes_generator", False))
    return str(choices.get("generator", NO_GENERATOR)) if takes else NO_GENERATOR


def generator_config(cfg: DictConfig) -> DictConfig:
    """The job's generator config, resolved, trained and sampled where ``trainer`` says.

    The model generators' configs read the experiment's training budget
    (``budget.generator_train``) and the job's ``window.length`` (``conf/generator/*.yaml``);
    resolving them here, where the job's config is whole, keeps those values in a copy that is
    merged or instantiated on its own (its display block left out). Augmentations, which do
    not train, get no trainer.
    """
    node = buildable(OmegaConf.create(OmegaConf.to_container(cfg.generator, resolve=True)))
    if "train" in node:
        node.train.accelerator = cfg.trainer.accelerator
        node.train.devices = cfg.trainer.devices
        node.train.strategy = cfg.trainer.strategy
        node.device = "cuda" if cfg.trainer.accelerator in ("gpu", "cuda") else "cpu"
    return node


def classifier_config(cfg: DictConfig) -> DictConfig:
    """The job's classifier config, resolved and without its display block: what each of the
    cell's classifiers is instantiated from."""
    return buildable(OmegaConf.create(OmegaConf.to_container(cfg.classifier, resolve=True)))


def display_tags(cfg: DictConfig, generator: str) -> dict[str, str]:
    """``<part>_<key>`` for each entry of the method's, generator's and classifier's display
    blocks (``method_label``, ``generator_order``, ...): what reports show a run's rows by,
    read from the run itself."""
    parts = {"method": cfg.method, "classifier": cfg.classifier}
    if generator != NO_GENERATOR:
        parts["generator"] = cfg.generator
    tags = {}
    for part, node in parts.items():
        for key, value in (node.get(DISPLAY) or {}).items():
            tags[f"{part}_{key}"] = display_text(value)
    return tags


def job_name(cfg: DictConfig, choices: Mapping[str, Any]) -> str:
    """The job's MLflow run name: its cell, and the ablation point it varies if any."""
    generator = generator_name(cfg, choices)
    name = cell_name(cfg.scenario.name, cfg.method.name, generator, choices["classifier"])
    ablation = cfg.get("ablation")  # set by +ablation=<knob>_<value> (conf/ablation_points.yaml)
    return name if ablation is None else f"{name} ({ablation.knob}={ablation.value})"


def job_tags(cfg: DictConfig, choices: Mapping[str, Any], overrides: list[str]) -> dict[str, str]:
    """The tags a job's run carries: what reports read to tell cells, sweeps and variants apart.

    Raises :class:`ChatEMGError` when the data config names no dataset it can read.
    """
    generator = generator_name(cfg, choices)
    train_dataset, infer_dataset = dataset_names(cfg)
    tags = {
        "dataset": dataset_tag(train_dataset, infer_dataset),
        "train_dataset": train_dataset,
        "infer_dataset": infer_dataset,
        "scenario": cfg.scenario.name,
        "method": cfg.method.name,
        "generator": generator,
        "classifier": choices["classifier"],
        "sweep_id": cfg.sweep_id,
        "simulated": str("simulated" in (train_dataset, infer_dataset)).lower(),
        "git_sha": git_sha(),
        "command": shlex.join(["chatemg-bench", *sys.argv[1:]]),
        # this job's own overrides: what a report uses to tell a sweep's variants apart
        "overrides": json.dumps(list(overrides)),
    }
    design = cfg.report.get("design")
    if design:  # the study design whose families the report reads (chatemg.report.design)
        tags["design"] = str(design)
    ablation = cfg.get("ablation")
    if ablation is not None:  # which design choice this run varies, for the report's figure
        tags |= {"ablation_knob": str(ablation.knob), "ablation_value": str(ablation.value)}
    tags |= display_tags(cfg, generator)
    tags |= source_tags("chatemg-bench")
    if os.environ.get(PARENT_ENV):  # a sweep's job: a child of the sweep's run
        tags[PARENT_TAG] = os.environ[PARENT_ENV]
    return tags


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


def cell_spec(cfg: DictConfig, method: type[TrainingMethod]) -> CellSpec:
    """What a job's cell runs, from its composed config (benchmarks that replay a cell's
    protocol outside a tracked job take the same)."""
    return CellSpec(
        method=method,
        window=WindowSpec(cfg.window.length, cfg.window.stride, cfg.window.single_intent),
        prompt_length=cfg.prompt_length,
        n_synthetic=cfg.n_synthetic,
        pretrain_stride=cfg.pretrain_stride,
        nrmse_windows=cfg.nrmse_windows,
        nrmse_recordings=cfg.nrmse_recordings,
        quality_samples=cfg.quality_samples,
        seed=cfg.seed,
        support_seconds=cfg.scenario.get("support_seconds"),
        query=QueryMode(cfg.scenario.get("query", QueryMode.SAME_RECORDING)),
        stream_every=cfg.get("stream_every", CellSpec.stream_every),
        controller=_controller(cfg),
    )


def _controller(cfg: DictConfig) -> Controller:
    """``controller`` (bench.yaml): what stands between the felt replay's classifier and the
    orthosis."""
    try:
        return Controller.from_params(cfg.get("controller"))
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"controller: {exc}") from None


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


def quality_metrics(intent: str, values: list[Quality]) -> dict[str, float]:
    """``<metric>/<intent>``: each quality field's mean over the scored recordings."""
    out = {}
    for field_name, metric in QUALITY_METRICS.items():
        numbers = [getattr(q, field_name) for q in values]
        numbers = [v for v in numbers if v is not None and np.isfinite(v)]
        if numbers:
            out[f"{metric}/{intent}"] = float(np.mean(numbers))
    return out


def log_result(
    run: JobRun,
    result: CellResult,
    spec: CellSpec,
    name: str,
    embed: Callable[[np.ndarray], np.ndarray] | None = None,
) -> float:
    """Log a finished cell: its metrics, per-recording table and figures; its accuracy.

    ``embed`` computes the t-SNE figure's embeddings (default: afresh, see ``tsne_figure``).
    """
    table = result.recordings
    summary = summarize_subjects(table)
    metrics = {
        "accuracy": float(table["accuracy"].mean()),
        "accuracy_std": float(table["accuracy"].std(ddof=0)),
        "accuracy_subject_average": summary.average,
        "n_recordings": len(table),
        "generators_trained": result.generators_trained,
        "generators_reused": result.generators_reused,
    }
    metrics |= {f"accuracy/{subject}": value for subject, value in summary.mean.items()}
    for metric in ("balanced_accuracy", "accuracy_pure", "balanced_accuracy_pure", *FELT):
        if metric in table and table[metric].notna().any():  # over recordings that have it
            metrics[metric] = float(table[metric].mean())
    for intent, values in result.quality.items():
        metrics |= quality_metrics(intent, values)
    for intent, scores in result.discrimination.items():
        metrics |= {
            f"{name}/{intent}": value
            for name, value in scores.metrics().items()
            if np.isfinite(value)
        }
    for control in CONTROLS:  # averaged as accuracy_subject_average is: subjects first
        if control in table and table[control].notna().any():
            metrics[control] = float(table.groupby("subject")[control].mean().mean())
    run.log_metrics(metrics)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "recordings.csv"
        table.to_csv(path, index=False)
        run.log_artifact(path, "results")
    if "synthetic" in result.examples:
        rec_id, support, query, synthetic = result.examples["synthetic"]
        title = f"{name} - {rec_id}"
        run.log_figure(tsne_figure(synthetic, query, title, spec.seed, embed), "figures/tsne.png")
        run.log_figure(
            samples_figure(support, synthetic, spec.prompt_length, title), "figures/samples.png"
        )
    if result.curves:
        figure = learning_curves_figure(result.curves, f"{name}: generators' validation loss")
        run.log_figure(figure, "figures/learning_curves.png")
    return metrics["accuracy"]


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
