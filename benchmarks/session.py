"""Time the one-session protocol: load, generate, train and first prediction, per classifier.

For each classifier, ``chatemg-adapt``'s work on one simulated recording (support = its first
motion, synthetic windows per intent from the CPU generator) is timed stage by stage, then the
bundle's first streamed prediction, at two counts side by side: ``default``, the classifier's
count chosen from the measured dose of windows (``conf/session_windows.yaml``, what
``chatemg-adapt`` makes unless told), and ``paper``, the paper's 1000 (``--paper-windows``);
``--n-synthetic N`` times one count of its own instead. Each adaptation is set against the
session's goals (:data:`GOALS`, seconds). Generators are freshly initialised: sampling
and training costs do not depend on what the weights learned. ``scaling`` times the
generation of one intent for several ``n_synthetic`` and prompt lengths. The paper-size
generator runs where a GPU is present (or with ``--paper`` on CPU, slowly).

    .venv/bin/python benchmarks/session.py --json
    .venv/bin/python benchmarks/session.py --scaling-n 100,1000 --scaling-prompt 50,150 --json

Measured numbers: benchmarks/session.md.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from functools import partial

import torch
from hydra.utils import instantiate

from chatemg.cli.adapt import classifier_config
from chatemg.config import group_option
from chatemg.data.simulated import SimulatorConfig, simulate
from chatemg.generators import ChatEMGGenerator
from chatemg.generators.decoding.engines import COMPILE_MODES
from chatemg.intents import INTENTS, Intent
from chatemg.paper import N_SYNTHETIC
from chatemg.provenance import git_sha, machine, machine_line
from chatemg.session.adapt import AdaptSettings, adapt, default_n_synthetic
from chatemg.session.stream import replay
from chatemg.synthesis import synthesize


def untrained_generator(name: str, device: str, compile: str) -> ChatEMGGenerator:
    """A packaged generator config with freshly initialised weights, decoding with the
    ``compile`` step (``chatemg-adapt --compile``)."""
    generator = instantiate(group_option("generator", name))
    generator.device, generator.compile = device, compile
    torch.manual_seed(0)
    generator.network = generator._build().to(device).eval()
    return generator


def classifier_factory(name: str, seed: int):
    config = classifier_config(name, seed)
    return lambda: instantiate(config)


#: Seconds an adaptation may take per classifier (issue 40): at the default count, and at the
#: paper's count.
GOALS = {
    "default": {"lda": 60.0, "rf": 60.0, "transformer": 120.0},
    "paper": {"lda": 90.0, "rf": 90.0, "transformer": 150.0},
}


def window_counts(n_synthetic: int | None, classifier: str) -> dict[str, int]:
    """The counts one classifier is timed at: ``--n-synthetic``'s alone, else the default
    and the paper's."""
    if n_synthetic is not None:
        return {str(n_synthetic): n_synthetic}
    return {"default": default_n_synthetic(classifier), "paper": N_SYNTHETIC}


def time_adapt(
    recording, generator_name: str, device: str, classifier: str, n: int, seed: int, compile: str
):
    """Stage seconds of one adaptation (load = building the generators) and first prediction."""
    started = time.perf_counter()
    generators = {i: untrained_generator(generator_name, device, compile) for i in INTENTS}
    load = time.perf_counter() - started
    bundle = adapt(
        recording, generators, classifier_factory(classifier, seed),
        AdaptSettings(classifier, n_synthetic=n, seed=seed),
    )  # fmt: skip
    stages = {"load": load, **bundle.summary["seconds"]}
    started = time.perf_counter()
    first = replay(bundle, recording.envelope[: bundle.window_length])
    stages["first_prediction"] = time.perf_counter() - started
    stages["first_prediction_latency"] = float(first.predictions["latency_ms"].iloc[0]) / 1000
    return stages


def time_generation(
    recording, device: str, n: int, prompt_length: int, seed: int, compile: str
) -> float:
    generator = untrained_generator("chatemg", device, compile)
    started = time.perf_counter()
    synthesize(recording, {Intent.OPEN: generator}, n, 256, prompt_length, seed)
    return time.perf_counter() - started


def main(argv: list[str] | None = None) -> dict[str, object]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--classifiers", default="lda,rf,transformer")
    parser.add_argument(
        "--n-synthetic", type=int, default=None,
        help="time this count per intent only (default: the default count and the paper's)",
    )  # fmt: skip
    parser.add_argument("--scaling-n", default="100,1000,5000")
    parser.add_argument("--scaling-prompt", default="50,100,150")
    parser.add_argument("--paper", action="store_true", help="paper-size generator on CPU too")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--compile",
        choices=COMPILE_MODES,
        default="auto",
        help="the generators' decoding step, as chatemg-adapt --compile (default auto, as"
        " there); the inductor cache is CHATEMG_CACHE's: empty it for a cold-cache time",
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object last")
    args = parser.parse_args(argv)

    device = "cuda" if torch.cuda.is_available() else "cpu"
    recording = simulate(SimulatorConfig(n_subjects=1, recordings_per_condition=1))[0]
    generators = {"chatemg": "cpu"}
    if device == "cuda" or args.paper:
        generators["chatemg_paper"] = device
    stage_seconds: dict[str, dict[str, dict[str, dict[str, float]]]] = {}
    counts: dict[str, dict[str, int]] = {}
    for generator, where in generators.items():
        stage_seconds[generator] = {}
        for classifier in args.classifiers.split(","):
            for label, n in window_counts(args.n_synthetic, classifier).items():
                counts.setdefault(label, {})[classifier] = n
                stages = time_adapt(
                    recording, generator, where, classifier, n, args.seed, args.compile
                )
                stage_seconds[generator].setdefault(label, {})[classifier] = stages
                times = ", ".join(f"{k} {v:.2f} s" for k, v in stages.items())
                print(f"{generator} on {where}, {classifier}, {n} per intent ({label}): {times}")
    adapt_seconds = {
        label: {c: s["load"] + s["support"] + s["generate"] + s["train"] for c, s in by_clf.items()}
        for label, by_clf in stage_seconds["chatemg"].items()
    }
    within_goals = {
        label: {c: seconds <= GOALS[label][c] for c, seconds in by_clf.items() if c in GOALS[label]}
        for label, by_clf in adapt_seconds.items()
        if label in GOALS
    }
    scaling = {"n_synthetic": {}, "prompt_length": {}}
    generation = partial(time_generation, recording, "cpu", seed=args.seed, compile=args.compile)
    for n in (int(v) for v in args.scaling_n.split(",")):
        scaling["n_synthetic"][n] = generation(n, 150)
        print(f"generate {n} windows (one intent, prompt 150): {scaling['n_synthetic'][n]:.1f} s")
    for p in (int(v) for v in args.scaling_prompt.split(",")):
        scaling["prompt_length"][p] = generation(100, p)
        print(f"generate 100 windows (one intent, prompt {p}): {scaling['prompt_length'][p]:.1f} s")
    result = {
        "benchmark": "session",
        "git_sha": git_sha(),
        "device": device,
        "threads": torch.get_num_threads(),
        "load_average": os.getloadavg(),
        "machine": machine(),
        "n_synthetic": counts,
        "compile": args.compile,
        "adapt_seconds": adapt_seconds,
        "goals": GOALS,
        "within_goals": within_goals,
        "stage_seconds": stage_seconds,
        "scaling": scaling,
    }
    if args.json:
        print(json.dumps(result))
    else:
        print(machine_line(result["machine"]))
    return result


if __name__ == "__main__":
    main()
