"""``chatemg-adapt``: one motion of a new patient -> synthetic windows -> a classifier bundle.

Generators are named by the MLflow run of a synthetic ``chatemg-bench`` job (``--run-id``;
its ``generators`` tag lists their store keys per fold), by registered models (``--generators
relax=models:/NAME@ALIAS,open=...,close=...``) or by store keys (``--generator-keys``); an
intent-conditioned model (``generator=chatemg_conditioned``) is named for every intent, loaded
once, and gives each intent its view. The
local store is a cache: a generator it lacks comes from the tracking server's registry,
checked against its content key. The window and prompt lengths are those of the run that
trained the generators (:mod:`chatemg.cli.window_args`). The command writes the bundle, prints
the time of each stage and logs an MLflow run, with the bundle as a registered model
(``chatemg-infer models:/...`` uses it from any machine that reaches the server).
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

from chatemg.cli.common import add_tracking_argument, command_parser, run_command
from chatemg.cli.recording_args import add_recording_arguments, read_recording
from chatemg.cli.window_args import add_window_arguments, check_lengths, window_lengths
from chatemg.config import group_option
from chatemg.data.lineage import recordings_dataset
from chatemg.errors import ChatEMGError, ConfigError
from chatemg.generators import IntentGenerator, TwoBranchGenerator
from chatemg.generators.decoding.engines import COMPILE_MODES
from chatemg.intents import INTENTS, Intent
from chatemg.mlflow_models import resolve_version
from chatemg.paper import N_SYNTHETIC
from chatemg.protocol.windows import WindowSpec
from chatemg.provenance import git_sha
from chatemg.recording import RecordingSet
from chatemg.session.adapt import AdaptSettings, adapt, default_n_synthetic, windows_reason
from chatemg.session.logged import bundle_name, log_bundle
from chatemg.synthesis import check_n_synthetic
from chatemg.tracking import browse_line, check_reachable, job_run, source_tags
from chatemg.zoo import (
    GeneratorStore,
    ModelRegistry,
    entry_meta,
    fetch_model,
    load_generators,
    served_intents,
)

DEFAULT_STORE = ".chatemg/generators"


def parser() -> argparse.ArgumentParser:
    p = command_parser("chatemg-adapt", __doc__)
    add_recording_arguments(p)
    source = p.add_mutually_exclusive_group(required=True)
    source.add_argument("--run-id", help="MLflow run of a synthetic chatemg-bench job")
    source.add_argument(
        "--generators", help="relax=models:/NAME@ALIAS,open=...,close=... (registered models)"
    )
    source.add_argument("--generator-keys", help="relax=KEY,open=KEY,close=KEY in --store")
    p.add_argument("--fold", help="which fold's generators of --run-id (if it has several)")
    p.add_argument(
        "--store", help="generator cache (default: $CHATEMG_STORE, else the run's, else"
        f" {DEFAULT_STORE})"
    )  # fmt: skip
    p.add_argument(
        "--model-name", help="register the bundle as (default chatemg-bundle-DATASET-SUBJECT-CLF)"
    )
    p.add_argument("--classifier", default="lda", help="conf/classifier option (lda, rf, ...)")
    count = p.add_mutually_exclusive_group()
    count.add_argument(
        "--n-synthetic", type=int, default=None,
        help="windows per intent, 0 for none (Self (balanced)); default: the classifier's count"
        " in conf/session_windows.yaml, chosen from the decided study it names (reports/confirm)",
    )  # fmt: skip
    count.add_argument(
        "--paper-windows", action="store_true",
        help=f"the paper's {N_SYNTHETIC} windows per intent",
    )  # fmt: skip
    p.add_argument("--support-seconds", type=float, default=None, help="support budget")
    add_window_arguments(p)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--compile",
        choices=COMPILE_MODES,
        default="auto",
        help="the generators' decoding step (generator.compile): auto compiles it"
        f" where the call repays a compile, as the paper's {N_SYNTHETIC} windows per intent do",
    )
    p.add_argument("--out", type=Path, required=True, help="bundle folder to write")
    add_tracking_argument(p)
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


def n_synthetic(args: argparse.Namespace) -> int:
    """``--n-synthetic``, else the paper's count with ``--paper-windows``, else the classifier's
    count chosen from data (:func:`~chatemg.session.adapt.default_n_synthetic`)."""
    if args.n_synthetic is not None:
        return check_n_synthetic(args.n_synthetic, "--n-synthetic")
    if args.paper_windows:
        return N_SYNTHETIC
    return default_n_synthetic(args.classifier)


def _parse_pairs(text: str) -> dict[str, str]:
    """``relax=A,open=B,close=C`` -> ``{"relax": "A", ...}``."""
    return dict(item.partition("=")[::2] for item in text.split(","))


def _per_intent(option: str, pairs: dict[str, str]) -> dict[Intent, str]:
    """One value per intent from ``{label: value}`` (all three intents, nothing else)."""
    labels = {i.label: i for i in INTENTS}
    unknown = sorted(set(pairs) - set(labels))
    missing = [label for label in labels if not pairs.get(label)]
    if unknown or missing:
        problem = f"unknown intent(s) {', '.join(unknown)}" if unknown else ""
        problem = problem or f"lacks intent(s) {', '.join(missing)}"
        raise ConfigError(f"{option}: {problem}; give relax=...,open=...,close=...")
    return {labels[label]: value for label, value in pairs.items()}


def _generators(
    args: argparse.Namespace,
) -> tuple[dict[Intent, IntentGenerator], dict, list[str]]:
    """The three generators the arguments name, their provenance for the bundle, and the
    MLflow runs that trained them (none known for bare store keys)."""
    if args.generators:
        models = _per_intent("--generators", _parse_pairs(args.generators))
        store = _store(args, None)
        folders = {}
        for intent, model_uri in models.items():
            folders[intent] = fetch_model(args.tracking_uri, model_uri, store)
            if intent not in served_intents(folders[intent]):
                raise ConfigError(
                    f"--generators: {model_uri} generates {entry_meta(folders[intent])['intent']},"
                    f" not {intent.label}"
                )
        generators = load_generators(folders)
        provenance = {"models": {i.label: m for i, m in models.items()}}
        runs = [resolve_version(args.tracking_uri, m).run_id for m in models.values()]
        return generators, {**provenance, "store": str(store.root)}, [r for r in runs if r]
    if args.generator_keys:
        keys = _per_intent("--generator-keys", _parse_pairs(args.generator_keys))
        store = _store(args, None)
    else:
        keys, run_store = _run_generator_keys(args)
        store = _store(args, run_store)
    registry = ModelRegistry(args.tracking_uri)
    folders = {}
    for intent, key in keys.items():
        folders[intent] = store.get(key) or registry.fetch(key, store)
        if folders[intent] is None:
            raise ChatEMGError(
                f"generator {key} ({intent.label}) is neither in the store {store.root} nor"
                f" registered on {args.tracking_uri}"
            )
    generators = load_generators(folders)  # a conditioned model: loaded once, a view each
    keys_by_label = {i.label: k for i, k in keys.items()}
    provenance = {"store": str(store.root), "keys": keys_by_label, "run_id": args.run_id}
    return generators, provenance, [args.run_id] if args.run_id else []


def _store(args: argparse.Namespace, run_store: str | None) -> GeneratorStore:
    """--store, else $CHATEMG_STORE, else the store the run used, else the default."""
    return GeneratorStore(
        args.store or os.environ.get("CHATEMG_STORE") or run_store or DEFAULT_STORE
    )


def _run_generator_keys(args: argparse.Namespace) -> tuple[dict[Intent, str], str | None]:
    """Store keys per intent of ``--run-id``, and the store that run used."""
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
    return _per_intent(f"run {args.run_id}", by_fold[fold]), run.data.params.get("store")


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)

    def body() -> None:
        started = time.perf_counter()
        check_reachable(args.tracking_uri)
        generators, provenance, runs = _generators(args)
        for generator in generators.values():  # how it decodes: no part of what it learned
            if isinstance(generator, TwoBranchGenerator):  # ChatEMG's and the variational
                generator.compile = args.compile
        window, prompt = window_lengths(args, args.tracking_uri, runs)
        check_lengths(window, prompt, generators)
        recording = read_recording(args, causal=True)  # the envelope a live loop sees
        classifier_cfg = classifier_config(args.classifier, args.seed)
        load_seconds = time.perf_counter() - started
        if args.n_synthetic is None and not args.paper_windows:
            print(f"windows: {windows_reason(args.classifier)}")
        settings = AdaptSettings(
            classifier_name=args.classifier,
            n_synthetic=n_synthetic(args),
            window=WindowSpec(window.value),
            prompt_length=prompt.value,
            support_seconds=args.support_seconds,
            seed=args.seed,
        )
        tags = {"recording": recording.id, "classifier": args.classifier, "git_sha": git_sha()}
        tags |= source_tags("chatemg-adapt")
        with job_run(args.tracking_uri, args.experiment, f"adapt/{recording.id}", tags) as run:
            support = RecordingSet([recording])
            run.log_datasets({"training": recordings_dataset(support, recording.id, args.root)})
            bundle = adapt(
                recording, generators, lambda: instantiate(classifier_cfg), settings, provenance
            )
            seconds = {"load": load_seconds, **bundle.summary["seconds"]}
            bundle.summary["seconds"] = seconds
            seconds["total"] = time.perf_counter() - started
            bundle.save(args.out)
            lengths = {"window.length": window.value, "prompt_length": prompt.value}
            run.log_params({k: str(v) for k, v in (vars(args) | lengths).items()})
            run.log_metrics({f"seconds/{k}": v for k, v in seconds.items()})
            run.log_metrics(
                {"support_windows": bundle.summary["support_windows"],
                 "synthetic_windows": bundle.summary["synthetic_windows"]}
            )  # fmt: skip
            run.log_artifact(args.out / "bundle.json", "bundle")
            name = args.model_name or bundle_name(
                recording.dataset, recording.subject, args.classifier
            )
            version = log_bundle(args.tracking_uri, run.run_id, args.out, bundle, name)
        stages = ", ".join(f"{k} {v:.1f} s" for k, v in seconds.items())
        print(f"bundle: {args.out} ({bundle.summary['synthetic_windows']} synthetic windows)")
        print(f"model: models:/{version.name}/{version.version} on {args.tracking_uri}")
        print(f"time: {stages}")
        print(browse_line(args.tracking_uri, args.experiment, run.run_id))

    return run_command("chatemg-adapt", body)


if __name__ == "__main__":
    sys.exit(main())
