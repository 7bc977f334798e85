"""``chatemg-adapt``: one motion of a new patient -> synthetic windows -> a classifier bundle.

Generators come from the reuse store that ``chatemg-bench`` filled: name them by the MLflow
run of a synthetic job (``--run-id``; its ``generators`` tag lists the store keys per fold and
its config names the store) or by their keys (``--generator-keys relax=K,open=K,close=K``).
The command writes the bundle, prints the time of each stage and logs an MLflow run.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

from hydra.utils import instantiate
from mlflow.exceptions import MlflowException
from mlflow.tracking import MlflowClient
from omegaconf import DictConfig, OmegaConf

from chatemg.cli.common import run_command
from chatemg.cli.recording_args import add_recording_arguments, read_recording
from chatemg.config import group_option
from chatemg.errors import ChatEMGError, ConfigError
from chatemg.generators.reuse import load_stored
from chatemg.generators.store import GeneratorStore
from chatemg.intents import INTENTS
from chatemg.protocol.windows import WindowSpec
from chatemg.provenance import git_sha
from chatemg.session.adapt import AdaptSettings, adapt
from chatemg.tracking import check_reachable, job_run

DEFAULT_TRACKING_URI = "sqlite:///mlflow.db"


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="chatemg-adapt", description=__doc__.splitlines()[0])
    add_recording_arguments(p)
    source = p.add_mutually_exclusive_group(required=True)
    source.add_argument("--run-id", help="MLflow run of a synthetic chatemg-bench job")
    source.add_argument("--generator-keys", help="relax=KEY,open=KEY,close=KEY in --store")
    p.add_argument("--fold", help="which fold's generators of --run-id (if it has several)")
    p.add_argument("--store", help="generator store (default: the run's, or $CHATEMG_STORE)")
    p.add_argument("--classifier", default="lda", help="conf/classifier option (lda, rf, ...)")
    p.add_argument("--n-synthetic", type=int, default=1000, help="windows per intent")
    p.add_argument("--support-seconds", type=float, default=None, help="support budget")
    p.add_argument("--window-length", type=int, default=256)
    p.add_argument("--prompt-length", type=int, default=150)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, required=True, help="bundle folder to write")
    p.add_argument(
        "--tracking-uri", default=os.environ.get("MLFLOW_TRACKING_URI", DEFAULT_TRACKING_URI)
    )
    p.add_argument("--experiment", default="chatemg-adapt")
    return p


def classifier_config(name: str, seed: int) -> DictConfig:
    """Classifier option ``name`` resolved outside Hydra, ready to instantiate.

    The classifier configs take ``seed`` and ``trainer`` from the benchmark's root config, so
    they are loaded under a minimal root holding both (CPU training).
    """
    try:
        classifier = group_option("classifier", name)
    except ConfigError as exc:
        raise ConfigError(f"--classifier: {exc}") from None
    root = {"seed": seed, "trainer": {"accelerator": "cpu", "devices": 1}}
    return OmegaConf.create({**root, "classifier": classifier}).classifier


def _generator_keys(args: argparse.Namespace) -> tuple[dict[str, str], str | None]:
    """Store keys per intent, and the store the run used (None for --generator-keys)."""
    if args.generator_keys:
        pairs = dict(item.partition("=")[::2] for item in args.generator_keys.split(","))
        return pairs, None
    check_reachable(args.tracking_uri)
    try:
        run = MlflowClient(tracking_uri=args.tracking_uri).get_run(args.run_id)
    except MlflowException:
        raise ChatEMGError(f"no MLflow run {args.run_id!r} in {args.tracking_uri}") from None
    if "generators" not in run.data.tags:
        raise ChatEMGError(f"run {args.run_id!r} is not a synthetic job with stored generators")
    by_fold = json.loads(run.data.tags["generators"])
    fold = args.fold or (next(iter(by_fold)) if len(by_fold) == 1 else None)
    if fold not in by_fold:
        raise ChatEMGError(
            f"run {args.run_id!r} has generators for folds {sorted(by_fold)}; pick one (--fold)"
        )
    return by_fold[fold], run.data.params.get("store")


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)

    def body() -> None:
        started = time.perf_counter()
        keys, run_store = _generator_keys(args)
        missing = [i.label for i in INTENTS if i.label not in keys]
        if missing:
            raise ConfigError(f"generator keys lack intent(s) {', '.join(missing)}")
        store = GeneratorStore(args.store or run_store or os.environ.get("CHATEMG_STORE", ""))
        generators = {i: load_stored(store, keys[i.label]) for i in INTENTS}
        recording = read_recording(args)
        classifier_cfg = classifier_config(args.classifier, args.seed)
        load_seconds = time.perf_counter() - started
        settings = AdaptSettings(
            classifier_name=args.classifier,
            n_synthetic=args.n_synthetic,
            window=WindowSpec(args.window_length),
            prompt_length=args.prompt_length,
            support_seconds=args.support_seconds,
            seed=args.seed,
        )
        provenance = {"store": str(store.root), "keys": keys, "run_id": args.run_id}
        tags = {"recording": recording.id, "classifier": args.classifier, "git_sha": git_sha()}
        with job_run(args.tracking_uri, args.experiment, f"adapt/{recording.id}", tags) as run:
            bundle = adapt(
                recording, generators, lambda: instantiate(classifier_cfg), settings, provenance
            )
            seconds = {"load": load_seconds, **bundle.summary["seconds"]}
            bundle.summary["seconds"] = seconds
            seconds["total"] = time.perf_counter() - started
            bundle.save(args.out)
            run.log_params({k: str(v) for k, v in vars(args).items()})
            run.log_metrics({f"seconds/{k}": v for k, v in seconds.items()})
            run.log_metrics(
                {"support_windows": bundle.summary["support_windows"],
                 "synthetic_windows": bundle.summary["synthetic_windows"]}
            )  # fmt: skip
            run.log_artifact(args.out / "bundle.json", "bundle")
        stages = ", ".join(f"{k} {v:.1f} s" for k, v in seconds.items())
        print(f"bundle: {args.out} ({bundle.summary['synthetic_windows']} synthetic windows)")
        print(f"time: {stages}")

    return run_command("chatemg-adapt", body)


if __name__ == "__main__":
    sys.exit(main())
