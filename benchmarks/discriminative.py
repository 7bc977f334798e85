"""The discriminative score's settings, measured: the forest's size and the floor.

:mod:`chatemg.generators.scoring.discriminative` tells real windows from synthetic ones with a
random forest in 5-fold cross-validation. Two of its choices rest on numbers this prints:

- ``trees_50``, ``trees_100``: the out-of-fold accuracy and seconds of one score at
  :data:`~chatemg.generators.scoring.discriminative.TREES` (50) trees and at 100, on
  ``--windows`` random walks against as many of another step size (``--step`` and
  ``--other-step`` envelope values a step, 8 channels of ``--length`` steps, scored after
  ``--prompt``), one pair of sets per seed (``--seeds``);
- ``floor``: :func:`~chatemg.generators.scoring.discriminative.discriminative_floor` (two
  random halves of one set: what the score reads when nothing differs) on ``--windows``
  random walks of ``--step``, one set per seed.

    .venv/bin/python benchmarks/discriminative.py --json

Measured numbers: benchmarks/discriminative.md.
"""

from __future__ import annotations

import argparse
import json
import time
from contextlib import contextmanager

import numpy as np

from chatemg.generators.scoring import discriminative
from chatemg.provenance import git_sha, machine, result_text


def random_walks(n: int, length: int, step: float, seed: int) -> np.ndarray:
    """``n`` windows (n, length, 8) of integer random walks from 500, ``step`` values a step
    (standard deviation), clipped to 0..999."""
    rng = np.random.default_rng(seed)
    steps = rng.normal(0.0, step, size=(n, length, 8))
    return np.clip(np.rint(500 + np.cumsum(steps, axis=1)), 0, 999).astype(np.int16)


@contextmanager
def trees(n: int):
    """The score's forest at ``n`` trees for the block."""
    kept = discriminative.TREES
    discriminative.TREES = n
    try:
        yield
    finally:
        discriminative.TREES = kept


def forest_size(args: argparse.Namespace) -> dict[str, object]:
    out: dict[str, object] = {}
    for n in (discriminative.TREES, 100):
        accuracies, seconds = [], []
        for seed in range(args.seeds):
            real = random_walks(args.windows, args.length, args.step, 2 * seed)
            other = random_walks(args.windows, args.length, args.other_step, 2 * seed + 1)
            started = time.perf_counter()
            with trees(n):
                score = discriminative.discriminative_accuracy(real, other, args.prompt, seed)
            seconds.append(time.perf_counter() - started)
            accuracies.append(round(score.accuracy, 4))
        out[f"trees_{n}"] = {"accuracy": accuracies, "seconds": round(float(np.mean(seconds)), 2)}
    return out


def floors(args: argparse.Namespace) -> list[float]:
    return [
        round(
            discriminative.discriminative_floor(
                random_walks(args.windows, args.length, args.step, 100 + seed), args.prompt, seed
            ).accuracy,
            4,
        )
        for seed in range(args.seeds)
    ]


def main(argv: list[str] | None = None) -> dict[str, object]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--windows", type=int, default=240, help="windows of each set")
    parser.add_argument("--length", type=int, default=256)
    parser.add_argument("--prompt", type=int, default=150)
    parser.add_argument("--step", type=float, default=2.0)
    parser.add_argument("--other-step", type=float, default=2.1)
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--json", action="store_true", help="print one JSON object last")
    args = parser.parse_args(argv)
    result: dict[str, object] = {"benchmark": "discriminative", "git_sha": git_sha()}
    result |= {k: getattr(args, k) for k in ("windows", "length", "prompt", "step", "seeds")}
    result["other_step"] = args.other_step
    result |= forest_size(args)
    result["floor"] = floors(args)
    result["machine"] = machine()
    print(json.dumps(result) if args.json else result_text(result, 16))
    return result


if __name__ == "__main__":
    main()
