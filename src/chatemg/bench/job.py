"""A benchmark job's config shaped into what its cell runs: the method's class, the generator's
and the classifier's configs as they are built, and the cell's settings.

Benchmarks that replay a cell's protocol outside a tracked job (``benchmarks/``) take the same
shapes, so they run what a job runs.
"""

from __future__ import annotations

from hydra.utils import get_class
from omegaconf import DictConfig, OmegaConf

from chatemg.bench.spec import CellSpec, QueryMode, TrainingMethod
from chatemg.config import buildable
from chatemg.errors import ConfigError
from chatemg.protocol.windows import WindowSpec
from chatemg.session.controller import Controller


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
