"""Train a generator per intent on real training recordings and score it on held-out windows.

For each intent: the generator (a ``conf/generator/<name>.yaml``, with the training budget of
``--experiment``, ``public`` by default, as that experiment's jobs get it) is trained on the
intent's single-intent chunks of the ``--train`` recordings (wall time, steps and the
validation-loss curve are reported; with ``--store`` a model trained before is loaded
instead, so sampling settings such as ``--set temperature=0.5`` can be compared without
retraining); then it is scored on real single-intent windows of the ``--heldout`` recordings
(:mod:`chatemg.generators.scoring.scores`):

- ``nll``: teacher-forced cross-entropy per value on ``--nll-windows`` held-out windows,
  beside ``nll_floor``, the "last value + one-step-change histogram" predictor fitted on the
  training chunks, and ``nll_floor_momentum``, the next change given the previous one (a
  two-step Markov chain), on the same windows; ``nll_by_context`` repeats the model's NLL and
  the momentum floor on the same windows cut into pieces of 16 and 64 steps, so a model that
  gains nothing from a longer context shows the same gap over the floor at every length;
- ``energy_score`` of ``--samples`` completions of each of ``--windows`` prompts (the first
  ``--prompt`` steps), beside persistence (repeat the last prompt step), random walks of real
  one-step changes and the nearest training windows' continuations;
- ``nrmse`` of the first completion (normaliser 999) beside persistence's: the paper's
  number, which a perfect sampler cannot push below persistence on held segments;
- ``fidelity``: :func:`chatemg.generators.scoring.fidelity.continuation_fidelity` of the completions
  against the real continuations (generated, and ``_real``; ``reversion`` against the training
  chunks' mean level), and ``baselines``: the energy score and fidelity of persistence, the
  random walks and the nearest training continuations on the same prompts, the trivial
  generators every fidelity number is read against.

    .venv/bin/python benchmarks/generator_quality.py --dataset myoarmband \
        --root $CHATEMG_DATA_DIR/myoarmband --train condition=training0 \
        --heldout condition=Test0 --json
    .venv/bin/python benchmarks/generator_quality.py --dataset ciil \
        --root $CHATEMG_DATA_DIR/ciil --train condition=training \
        --heldout condition=trial_1 --json

``--validate SCENARIO`` replaces ``--train`` / ``--heldout`` by the validation split recipes
are chosen on (:mod:`chatemg.protocol.validation`, docs/method.md section 8): the scenario of
``--experiment`` (its data, subjects and pool), fitted on three quarters of the generator
pool's subjects and scored on the pool recordings of the rest, so no intent-inferral recording
is read:

    CHATEMG_DATA_DIR=... .venv/bin/python benchmarks/generator_quality.py --validate condition \
        --json
"""

from __future__ import annotations

import argparse
import json
import time
from functools import partial

import numpy as np
import torch
from hydra.utils import instantiate
from omegaconf import OmegaConf

from chatemg.bench.job import generator_config
from chatemg.bench.sources import job_data
from chatemg.config import compose_job
from chatemg.data.datasets import read_dataset
from chatemg.generators.scoring.fidelity import continuation_fidelity
from chatemg.generators.scoring.scores import (
    continuation_scores,
    energy_score,
    momentum_floor,
    nearest_continuations,
    persistence_forecast,
    random_walk,
    step_change_floor,
)
from chatemg.intents import INTENTS, Intent
from chatemg.protocol.scenarios import make_folds
from chatemg.protocol.validation import validation_split
from chatemg.protocol.windows import chunk_windows, intent_chunks
from chatemg.provenance import git_sha, machine, machine_line
from chatemg.recording import RecordingSet
from chatemg.zoo import GeneratorStore, fit_or_load


def heldout_windows(
    recordings: RecordingSet, intent: Intent, n: int, length: int, seed: int, stride: int = 32
) -> np.ndarray:
    """Up to ``n`` real single-intent windows of ``intent``, drawn without replacement.

    Cut from the intent's chunks (whole captures), not from the protocol layout: a stitched
    public recording splits its rest file in two halves shorter than a window.
    """
    chunks = [c for r in recordings for c in intent_chunks(r, intent, length)]
    if not chunks:
        raise SystemExit(f"no held-out {intent.label} run of {length} samples")
    x = chunk_windows(chunks, length, stride=stride)
    pick = np.random.default_rng(seed).permutation(len(x))[:n]
    return x[np.sort(pick)]


def validation_data(
    experiment: str, scenario: str, seed: int
) -> tuple[RecordingSet, RecordingSet, RecordingSet, str]:
    """The experiment's recordings for ``scenario``, its pool's fit and validation parts
    (:func:`chatemg.protocol.validation.validation_split`) and the dataset's name."""
    cfg = compose_job([f"experiment={experiment}", f"scenario={scenario}"])
    data = job_data(cfg)
    split = validation_split(data.recordings, make_folds(data.recordings, data.scenario), seed)
    return data.recordings, split.fit, split.validation, data.train_dataset


def nll_scores(
    generator: object, train_chunks: list[np.ndarray], windows: np.ndarray
) -> dict[str, float | None]:
    """The generator's teacher-forced loss (None if it has no likelihood) beside the floors."""
    score = getattr(generator, "nll", None)
    return {
        "nll": score(windows) if score is not None else None,
        "nll_floor": step_change_floor(train_chunks).nll(windows),
        "nll_floor_momentum": momentum_floor(train_chunks).nll(windows),
    }


def nll_by_context(
    generator: object, train_chunks: list[np.ndarray], windows: np.ndarray, steps: tuple[int, ...]
) -> dict[str, dict[str, float | None]]:
    """:func:`nll_scores` on ``windows`` cut into pieces of ``steps + 1`` samples each."""
    out = {}
    for n in steps:
        pieces = windows[:, : windows.shape[1] // (n + 1) * (n + 1)].reshape(-1, n + 1, 8)
        scores = nll_scores(generator, train_chunks, pieces)
        out[str(n)] = {k: scores[k] for k in ("nll", "nll_floor_momentum")}
    return out


def jsonable(fidelity: dict[str, float | np.ndarray]) -> dict[str, object]:
    """Fidelity measures rounded for one JSON line, NaN as null, per-channel arrays as lists."""

    def number(v: float) -> float | None:
        return round(float(v), 4) if np.isfinite(v) else None

    return {
        k: [number(x) for x in v] if isinstance(v, np.ndarray) else number(v)
        for k, v in fidelity.items()
    }


def baselines(
    real: np.ndarray,
    prompt: int,
    chunks: list[np.ndarray],
    m: int,
    seed: int,
    pool_level: np.ndarray,
) -> dict[str, dict[str, object]]:
    """Energy score and fidelity of the trivial generators on the same prompts (the real
    continuations' twins left out: they are the generator's)."""
    samples = {
        "persistence": persistence_forecast(real, prompt)[:, None],
        "random_walk": random_walk(real, prompt, chunks, m, seed),
        "nearest": nearest_continuations(real, prompt, chunks, m),
    }
    fidelity = partial(continuation_fidelity, prompt_length=prompt, pool_level=pool_level)
    return {
        name: {
            "energy_score": float(energy_score(real, drawn, prompt).mean()),
            "fidelity": {
                k: v for k, v in jsonable(fidelity(real, drawn)).items() if "_real" not in k
            },
        }
        for name, drawn in samples.items()
    }


def main(argv: list[str] | None = None) -> dict[str, object]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dataset", default="simulated")
    parser.add_argument("--root", default=None)
    parser.add_argument("--train", nargs="*", default=["condition=A"], help="key=value[,value]")
    parser.add_argument("--heldout", nargs="*", default=["condition=B"], help="key=value[,..]")
    parser.add_argument(
        "--validate", default=None, metavar="SCENARIO",
        help="score on the validation split of the scenario's generator pool instead",
    )  # fmt: skip
    parser.add_argument("--generator", default="chatemg", help="a conf/generator/ name")
    parser.add_argument(
        "--experiment", default="public", help="whose budget.generator_train trains the model"
    )
    parser.add_argument("--set", nargs="*", default=[], help="config overrides, a.b=value")
    parser.add_argument("--intents", default="relax,open,close")
    parser.add_argument("--windows", type=int, default=40, help="held-out prompts per intent")
    parser.add_argument("--samples", type=int, default=8, help="completions per prompt")
    parser.add_argument("--nll-windows", type=int, default=64, help="teacher-forced windows")
    parser.add_argument("--prompt", type=int, default=150)
    parser.add_argument("--length", type=int, default=256)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--threads", type=int, default=None)
    parser.add_argument("--store", default=None, help="reuse store: train once, re-sample later")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    if args.threads:
        torch.set_num_threads(args.threads)

    job = compose_job([f"experiment={args.experiment}", f"generator={args.generator}"])
    if args.validate:
        chosen = validation_data(args.experiment, args.validate, args.seed)
        recordings, train, heldout, dataset = chosen
    else:
        recordings = read_dataset(args.dataset, args.root)
        train, heldout = recordings.select_pairs(args.train), recordings.select_pairs(args.heldout)
        dataset = args.dataset
    config = generator_config(job)  # with the experiment's training budget, as its jobs
    OmegaConf.set_struct(config, False)  # overrides may name fields the YAML leaves at defaults
    config = OmegaConf.merge(config, OmegaConf.from_dotlist(args.set))
    intents = [i for i in INTENTS if i.label in args.intents.split(",")]
    results: dict[str, object] = {}
    for intent in intents:
        chunks = [c for r in train for c in intent_chunks(r, intent, args.length + 1)]
        generator = instantiate(config)
        start = time.perf_counter()
        store = GeneratorStore(args.store) if args.store else None
        reused = fit_or_load(generator, chunks, intent, args.seed, store)
        train_seconds = time.perf_counter() - start
        real = heldout_windows(heldout, intent, args.windows, args.length, args.seed)
        start = time.perf_counter()
        repeated = np.repeat(real, args.samples, axis=0)  # each prompt m times in a row
        synthetic = generator.complete(repeated, args.prompt, seed=args.seed)
        samples = synthetic.reshape(len(real), args.samples, *real.shape[1:])
        sample_seconds = time.perf_counter() - start
        block = getattr(getattr(generator, "model", None), "block_size", args.length)
        teacher = heldout_windows(
            heldout, intent, args.nll_windows, block + 1, args.seed, stride=block + 1
        )
        trained = getattr(generator, "result", None)
        pool_level = np.concatenate(chunks).mean(axis=0)  # what reversion is measured against
        results[intent.label] = {
            "chunks": len(chunks),
            "chunk_samples": int(sum(len(c) for c in chunks)),
            "train_seconds": round(train_seconds, 1),
            "loaded_from_store": reused,
            "steps": trained.steps if trained else 0,
            "val_losses": [round(v, 4) for v in trained.val_losses] if trained else [],
            "best_val_loss": trained.best_val_loss if trained else None,
            "heldout_windows": len(real),
            "samples_per_prompt": args.samples,
            "prompt_length": args.prompt,
            "nll_windows": len(teacher),
            "sample_seconds": round(sample_seconds, 1),
            **nll_scores(generator, chunks, teacher),
            "nll_by_context": nll_by_context(generator, chunks, teacher, (16, 64)),
            **continuation_scores(real, samples, args.prompt, chunks, args.seed),
            "fidelity": jsonable(
                continuation_fidelity(real, samples, args.prompt, pool_level=pool_level)
            ),
            "baselines": baselines(real, args.prompt, chunks, args.samples, args.seed, pool_level),
        }
        if not args.json:
            print(intent.label, json.dumps(results[intent.label]))
    summary = {
        "dataset": dataset,
        "simulated": recordings.simulated,
        "validate": args.validate,
        "train": args.train if not args.validate else sorted({r.subject for r in train}),
        "heldout": args.heldout if not args.validate else sorted({r.subject for r in heldout}),
        "heldout_recordings": list(heldout.ids),
        "generator": args.generator,
        "experiment": args.experiment,
        "train_config": OmegaConf.to_container(config.train, resolve=True),
        "overrides": args.set,
        "threads": torch.get_num_threads(),
        "git_sha": git_sha(),
        "machine": machine(),
        "intents": results,
    }
    if args.json:
        print(json.dumps(summary))
    else:
        print(machine_line(summary["machine"]))
    return summary


if __name__ == "__main__":
    main()
