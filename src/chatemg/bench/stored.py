"""A benchmark run's synthetic windows, read back from the store it made them in.

Benchmarks that study a run's windows without training or sampling again (TSTR's ceiling, the
LDA factorial) take the run's ``generators`` tag - each fold's reuse keys by intent - and its
store; the windows come back as the run's cell made them, for the same recording and seed.
``--sweep`` finds both in MLflow (:func:`sweep_generators`): the sweep's synthetic run of the
benchmark's scenario, so a documented command names a sweep, not a tag copied by hand.
"""

from __future__ import annotations

import argparse
import json
import os
from dataclasses import dataclass
from pathlib import Path

from chatemg.bench.spec import CellSpec, ScoredRecording
from chatemg.intents import Intent
from chatemg.protocol.windows import Windows
from chatemg.synthesis import synthesize
from chatemg.zoo import GeneratorStore, load_generators


@dataclass(frozen=True)
class StoredSynthesis:
    """Where a run's synthetic windows are: its store and each fold's generator keys."""

    store: GeneratorStore
    keys: dict[str, dict[str, str]]  # fold -> intent label -> reuse key

    def windows(self, item: ScoredRecording, spec: CellSpec) -> Windows:
        """The recording's synthetic windows, as the run's cell made them (same seed);
        refused with the store's path where a key is not stored."""
        keys = {Intent[label.upper()]: key for label, key in self.keys[item.fold.name].items()}
        folders = {intent: self.store.get(key) for intent, key in keys.items()}
        if any(folder is None for folder in folders.values()):
            raise SystemExit(f"{self.store.root}: not every key of fold {item.fold.name} stored")
        generators = load_generators(folders)
        return synthesize(
            item.recording, generators, spec.n_synthetic, spec.window.length,
            spec.prompt_length, item.seed, self.store, keys,
            support_seconds=spec.support_seconds,
        )  # fmt: skip


def add_store_arguments(parser: argparse.ArgumentParser) -> None:
    """``--store`` and ``--keys``, or ``--sweep``: where a benchmark reads a run's synthetic
    windows."""
    parser.add_argument("--store", type=Path, help="the store a run made its windows in")
    parser.add_argument("--keys", help="that run's generators tag (JSON)")
    parser.add_argument(
        "--sweep", metavar="SWEEP_ID",
        help="read the keys and the store from this sweep's synthetic ChatEMG run of the"
        " scenario at the cell's seed (its store param, unless --store)",
    )  # fmt: skip
    parser.add_argument(
        "--tracking-uri", default=os.environ.get("MLFLOW_TRACKING_URI", "sqlite:///mlflow.db"),
        help="with --sweep: the MLflow store its runs are in (default $MLFLOW_TRACKING_URI,"
        " else sqlite:///mlflow.db, the benchmark's default)",
    )  # fmt: skip


def sweep_generators(
    uri: str, sweep: str, scenario: str, seed: int, generator: str = "chatemg"
) -> tuple[dict[str, dict[str, str]], str | None]:
    """The ``generators`` tag (fold -> intent -> key) and ``store`` param of ``sweep``'s
    synthetic run of ``scenario`` with ``generator`` at ``seed`` (ablation points left out).
    Its runs with other classifiers share the tag (the keys name the generators, not the
    classifier); runs that disagree are refused, with their ids, for ``--keys`` to pick one."""
    from mlflow.tracking import MlflowClient

    client = MlflowClient(tracking_uri=uri)
    experiments = [e.experiment_id for e in client.search_experiments()]
    wanted = {"sweep_id": sweep, "method": "synthetic", "generator": generator}
    wanted["scenario"] = scenario
    query = " and ".join(f"tags.{k} = '{v}'" for k, v in wanted.items())
    runs = [
        run
        for run in client.search_runs(experiments, f"{query} and params.seed = '{seed}'")
        if "generators" in run.data.tags and "ablation_knob" not in run.data.tags
    ]
    if not runs:
        raise SystemExit(
            f"{uri}: sweep {sweep} has no synthetic {generator} run of scenario {scenario} at"
            f" seed {seed} with stored generators"
        )
    if len({run.data.tags["generators"] for run in runs}) > 1:
        ids = ", ".join(run.info.run_id for run in runs)
        raise SystemExit(f"{uri}: sweep {sweep}'s runs {ids} name other generators: use --keys")
    return json.loads(runs[0].data.tags["generators"]), runs[0].data.params.get("store")


def stored_from(
    parser: argparse.ArgumentParser, args: argparse.Namespace, spec: CellSpec, scenario: str
) -> StoredSynthesis | None:
    """The run's stored windows the arguments name (None without them); refused, through the
    parser, where only one of ``--store`` and ``--keys`` is given, or ``--keys`` with
    ``--sweep``. ``--sweep`` looks up the run of ``scenario`` at the cell's seed (``spec``:
    the windows are remade at that seed, so they are the run's only if it ran at it)."""
    if args.sweep is not None:
        if args.keys is not None:
            parser.error("--sweep finds the keys: not with --keys")
        keys, store = sweep_generators(args.tracking_uri, args.sweep, scenario, spec.seed)
        if args.store is None and store is None:
            parser.error(f"sweep {args.sweep}'s run records no store: give --store")
        return StoredSynthesis(GeneratorStore(args.store or store), keys)
    if (args.store is None) != (args.keys is None):
        parser.error("--store and --keys go together")
    if args.keys is None:
        return None
    return StoredSynthesis(GeneratorStore(args.store), json.loads(args.keys))
