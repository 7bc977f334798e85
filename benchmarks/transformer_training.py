"""Time the transformer classifier's training on padded heads against narrow ones, side by side.

The classifier's attention runs on heads zero-padded to ``min_head_width`` numbers (16; issue
26: attention was three quarters of a training step at the default 8-number heads). Padding
must change only the time: this trains the same classifier on the same windows both ways
(``min_head_width=0`` is the narrow kernel of before) for several seeds, one after the other
in one process, and reports each way's training seconds, its query accuracies, their
difference seed by seed, and the seed-to-seed spread that difference is to be read against.

Windows come from the simulator: one subject, the first recording trains, the second is the
query. ``--windows`` caps the training windows, ``--epochs`` the epochs (early stopping as
in every fit).

    .venv/bin/python benchmarks/transformer_training.py --json
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np
import torch

from chatemg.classifiers import TransformerClassifier
from chatemg.data.simulated import SimulatorConfig, simulate
from chatemg.protocol.windows import Windows, WindowSpec, extract_windows
from chatemg.provenance import git_sha, machine, machine_line

WIDTHS = {"narrow": 0, "padded": TransformerClassifier.min_head_width}


def windows(recording, stride: int) -> Windows:
    """Every 256-step window of the whole recording."""
    return extract_windows(recording, [(0, len(recording.labels))], WindowSpec(stride=stride))


def fit_and_score(
    train: Windows, query: Windows, seed: int, epochs: int, width: int
) -> dict[str, float]:
    """Seconds to fit and query accuracy of one seed's classifier on heads of ``width``."""
    classifier = TransformerClassifier(seed=seed, max_epochs=epochs, min_head_width=width)
    started = time.perf_counter()
    classifier.fit(train.x, train.y)
    seconds = time.perf_counter() - started
    accuracy = float(np.mean(classifier.predict(query.x) == query.y))
    return {"seconds": seconds, "accuracy": accuracy, "epochs": classifier.result_.epochs}


def main(argv: list[str] | None = None) -> dict[str, object]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="0,1,2")
    parser.add_argument("--epochs", type=int, default=10)
    parser.add_argument("--windows", type=int, default=1500, help="training windows at most")
    parser.add_argument("--stride", type=int, default=4)
    parser.add_argument("--json", action="store_true", help="print one JSON object last")
    args = parser.parse_args(argv)

    recordings = simulate(SimulatorConfig(n_subjects=1, recordings_per_condition=1))
    train, query = windows(recordings[0], args.stride), windows(recordings[1], args.stride)
    keep = np.linspace(0, len(train) - 1, min(args.windows, len(train))).astype(int)
    train = Windows(train.x[keep], train.y[keep], train.ends[keep])

    load_before = os.getloadavg()[0]
    runs: dict[str, list[dict[str, float]]] = {name: [] for name in WIDTHS}
    seeds = [int(s) for s in args.seeds.split(",")]
    for seed in seeds:
        for name, width in WIDTHS.items():  # alternated, so drift in load hits both
            runs[name].append(fit_and_score(train, query, seed, args.epochs, width))
            print(f"seed {seed} {name}: {runs[name][-1]}", flush=True)

    def total(name: str, key: str) -> float:
        return float(sum(r[key] for r in runs[name]))

    accuracy = {name: [r["accuracy"] for r in rs] for name, rs in runs.items()}
    difference = [p - n for p, n in zip(accuracy["padded"], accuracy["narrow"], strict=True)]
    per_epoch = {n: total(n, "seconds") / total(n, "epochs") for n in WIDTHS}
    result = {
        "benchmark": "transformer_training",
        "git_sha": git_sha(),
        "threads": torch.get_num_threads(),
        "load_average_1min": [load_before, os.getloadavg()[0]],
        "machine": machine(),
        "train_windows": len(train),
        "query_windows": len(query),
        "seeds": seeds,
        "max_epochs": args.epochs,
        "seconds": {n: total(n, "seconds") for n in WIDTHS},
        "seconds_per_epoch": per_epoch,
        "speedup_per_epoch": per_epoch["narrow"] / per_epoch["padded"],
        "epochs": {n: [r["epochs"] for r in rs] for n, rs in runs.items()},
        "accuracy": accuracy,
        "accuracy_difference": difference,
        "max_abs_accuracy_difference": float(np.max(np.abs(difference))),
        "seed_sd_accuracy": {
            n: float(np.std(a, ddof=1)) if len(a) > 1 else None for n, a in accuracy.items()
        },
    }
    if args.json:
        print(json.dumps(result))
    else:
        print(machine_line(result["machine"]))
    return result


if __name__ == "__main__":
    main()
