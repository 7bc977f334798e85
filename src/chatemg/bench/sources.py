"""Which recordings a job reads and how its scenario maps onto them.

Three routes: one dataset (``data=simulated|myoarmband|ciil|chatemg_csv``); ``data=public``,
which picks the dataset by scenario; and ``scenario=transfer``, which reads the generators'
training recordings from one data config and the intent-inferral recordings from another
(each through its own reader, with the same envelope recipe), so a lab can adapt public
generators to its own patients' CSVs.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import cache
from typing import Any

from hydra.utils import instantiate
from mlflow.entities import Dataset
from omegaconf import DictConfig, OmegaConf

from chatemg.config import group_option, group_options
from chatemg.data.datasets import read_dataset
from chatemg.data.lineage import recordings_dataset
from chatemg.errors import ConfigError, ScenarioError
from chatemg.protocol.dataset_scenarios import scenario_for
from chatemg.protocol.scenarios import Fold, ScenarioSpec
from chatemg.recording import RecordingSet

TRANSFER = "transfer"


@dataclass(frozen=True)
class JobData:
    """A job's recordings, its scenario over them, and the dataset names its run is tagged with."""

    recordings: RecordingSet
    scenario: ScenarioSpec
    train_dataset: str
    infer_dataset: str
    train_root: str | None = None  # the folders read (None: the simulator), for lineage
    infer_root: str | None = None

    @property
    def dataset(self) -> str:
        return dataset_tag(self.train_dataset, self.infer_dataset)

    def datasets(self, folds: list[Fold], trains_on_pool: bool) -> dict[str, Dataset]:
        """The job's MLflow datasets by context: ``evaluation`` (the intent-inferral
        recordings) and, for a method that learns from other recordings, ``training``."""
        name = f"{self.dataset}/{self.scenario.name}"

        def of(ids: set[str], root: str | None, role: str) -> Dataset:
            chosen = RecordingSet(r for r in self.recordings if r.id in ids)
            return recordings_dataset(chosen, f"{name}/{role}", root)

        infer = {i for f in folds for i in f.infer_ids}
        found = {"evaluation": of(infer, self.infer_root, "evaluation")}
        if trains_on_pool:
            pool = {i for f in folds for i in f.pool_ids} | {i for f in folds for i in f.train_ids}
            found["training"] = of(pool, self.train_root, "training")
        return found


def dataset_tag(train: str, infer: str) -> str:
    """``myoarmband``, or ``myoarmband->chatemg_csv`` for a transfer: what runs are tagged."""
    return infer if train == infer else f"{train}->{infer}"


def data_source(cfg: DictConfig) -> DictConfig:
    """The data config of this job's scenario (``data=public`` routes per scenario)."""
    if "by_scenario" not in cfg.data:
        return cfg.data
    if cfg.scenario.name not in cfg.data.by_scenario:
        raise ConfigError(
            f"data.by_scenario has no dataset for scenario {cfg.scenario.name!r}; it has"
            f" {', '.join(cfg.data.by_scenario)}"
        )
    return cfg.data.by_scenario[cfg.scenario.name]


def dataset_names(cfg: DictConfig) -> tuple[str, str]:
    """(training dataset, intent-inferral dataset) of a job, without reading any data."""
    if cfg.scenario.name == TRANSFER:
        train = _named_source(cfg, "train").name
        return train, _named_source(cfg, "infer").name
    name = data_source(cfg).name
    return name, name


def job_data(cfg: DictConfig) -> JobData:
    """Read the job's recordings and build its scenario spec (see module doc)."""
    spec_fields = OmegaConf.to_container(cfg.scenario.spec, resolve=True)
    if cfg.scenario.name == TRANSFER:
        return _transfer(cfg, spec_fields)
    source = data_source(cfg)
    recordings = _read(source)
    # a data source may carry scenario defaults of its own (e.g. which subjects to adapt to)
    defaults = source.get("spec")
    fields = {**(OmegaConf.to_container(defaults, resolve=True) if defaults else {}), **spec_fields}
    scenario = scenario_for(source.name, cfg.scenario.name, **fields)
    root = _root(source, recordings)
    return JobData(recordings, scenario, source.name, source.name, root, root)


def _transfer(cfg: DictConfig, spec_fields: dict[str, Any]) -> JobData:
    sets = {}
    for role in ("train", "infer"):
        source = _named_source(cfg, role)
        chosen = _read(source)
        node = cfg.scenario.get(f"{role}_filter")
        filters = OmegaConf.to_container(node, resolve=True) if node else {}
        try:
            chosen = chosen.select(**filters)
        except KeyError as exc:
            raise ScenarioError(f"scenario.{role}_filter: {exc.args[0]}") from None
        if not len(chosen):
            raise ScenarioError(
                f"scenario.{role}_filter={filters} selects no recording of {source.name}"
            )
        sets[role] = (source.name, chosen, _root(source, chosen))
    (train_name, train, train_root), (infer_name, infer, infer_root) = sets["train"], sets["infer"]
    clash = set(train.ids) & set(infer.ids)
    if clash:
        raise ScenarioError(
            f"scenario=transfer: {len(clash)} recording id(s) appear in both datasets, e.g."
            f" {sorted(clash)[0]!r}; point data.train_root and data.infer_root at different data"
        )
    if train.simulated != infer.simulated:
        raise ScenarioError(
            "scenario=transfer: one dataset is simulated and the other real; chatemg never mixes"
            " them in one job"
        )
    recordings = RecordingSet([*train, *infer])
    scenario = ScenarioSpec(
        TRANSFER,
        train={"id": list(train.ids)},
        infer={"id": list(infer.ids)},
        **spec_fields,
    )
    return JobData(recordings, scenario, train_name, infer_name, train_root, infer_root)


def _root(source: DictConfig, recordings: RecordingSet) -> str | None:
    """The folder a data source was read from; None for the simulator."""
    if recordings.simulated or OmegaConf.is_missing(source, "root"):
        return None
    root = source.get("root")
    return None if root is None else str(root)


def _named_source(cfg: DictConfig, role: str) -> DictConfig:
    """Data option ``<scenario.<role>_data>`` with ``data.<role>_root`` as its root."""
    name = cfg.scenario.get(f"{role}_data")
    choices = [c for c in group_options("data") if c not in ("public", TRANSFER)]
    if name not in choices:
        raise ConfigError(
            f"scenario.{role}_data={name!r} is not a data config; use one of {', '.join(choices)}"
        )
    source = group_option("data", name)
    root = cfg.data.get(f"{role}_root")
    if root is not None:
        source.root = root
    return source


def _read(source: DictConfig) -> RecordingSet:
    if OmegaConf.is_missing(source, "root"):
        raise ConfigError(
            f"data {source.name!r} has no root folder: set data.root=PATH"
            " (data.train_root / data.infer_root with scenario=transfer)"
        )
    options = OmegaConf.to_container(source.get("options", {}), resolve=True)
    return _load(source.name, source.root, json.dumps(options, sort_keys=True))


@cache
def _load(name: str, root: str | None, options_json: str) -> RecordingSet:
    """Datasets read once per process: a sequential sweep's jobs share them."""
    options = instantiate(OmegaConf.create(json.loads(options_json)), _convert_="partial")
    return read_dataset(name, root, **options)
