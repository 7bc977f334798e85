"""Intent-inferral accuracy with the offline (centred) and the causal preprocessing, side by side.

Each dataset is read twice: with the offline recipe every reader uses (centred median filter
of 9, 40 ms of lookahead; raw Myo readers: DC removed with each file's mean) and with the
causal one (``read_dataset(causal=True)``, :mod:`chatemg.data.causal`: the median of the last
9 samples, 40 ms of delay; raw Myo readers: DC by the cumulative running mean). The simulator
has no raw path (it makes envelopes), so only its median filter differs. Per recording, LDA
(``LDAClassifier``, the paper's unregularised LDA) is trained on the support windows (the first
open-relax-close motion) and scored on the query windows (the rest); the same windows, cut
from the two envelopes. One JSON line per dataset (``--json``; else a table): the mean
accuracy of each path over recordings, their mean paired difference (causal - offline) and its
range, with the command, git sha and machine:

    CHATEMG_DATA_DIR=/work/shared/data python benchmarks/causal.py --json
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import sys
import time
from pathlib import Path

import numpy as np

from chatemg.classifiers import LDAClassifier
from chatemg.data.datasets import read_dataset
from chatemg.errors import ChatEMGError
from chatemg.protocol.splits import split_support_query
from chatemg.protocol.windows import WindowSpec
from chatemg.provenance import git_sha, machine, machine_line

#: the public datasets under $CHATEMG_DATA_DIR (folder names as in the shared data)
PUBLIC = {"myoarmband": "myoarmband", "ciil": "ciil"}


def accuracies(recordings, spec: WindowSpec) -> dict[str, float]:
    """Support-trained LDA's query accuracy per recording id (recordings without a split
    are left out)."""
    scores = {}
    for recording in recordings:
        try:
            split = split_support_query(recording, spec)
        except ChatEMGError:
            continue
        classifier = LDAClassifier().fit(split.support.x, split.support.y)
        scores[recording.id] = float((classifier.predict(split.query.x) == split.query.y).mean())
    return scores


def compare(name: str, root: Path | None, spec: WindowSpec, **options) -> dict:
    started = time.perf_counter()
    print(f"{name}: reading and scoring twice", file=sys.stderr)
    offline = accuracies(read_dataset(name, root, **options), spec)
    causal = accuracies(read_dataset(name, root, causal=True, **options), spec)
    common = sorted(set(offline) & set(causal))
    diff = np.array([causal[r] - offline[r] for r in common])
    return {
        "dataset": name,
        "recordings": len(common),
        "offline_accuracy": float(np.mean([offline[r] for r in common])),
        "causal_accuracy": float(np.mean([causal[r] for r in common])),
        "difference_mean": float(diff.mean()),
        "difference_min": float(diff.min()),
        "difference_max": float(diff.max()),
        "causal_worse": int((diff < 0).sum()),
        "seconds": time.perf_counter() - started,
        "options": {k: str(v) for k, v in options.items()},
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--json", action="store_true", help="one JSON line per dataset")
    p.add_argument(
        "--subjects", type=int, default=4, help="simulated subjects (default 4; 0: none)"
    )
    p.add_argument("--data-dir", default=os.environ.get("CHATEMG_DATA_DIR"))
    p.add_argument("--public", nargs="*", default=sorted(PUBLIC), help="public datasets to run")
    args = p.parse_args(argv)
    spec = WindowSpec()
    rows = [compare("simulated", None, spec, n_subjects=args.subjects)] if args.subjects else []
    if args.data_dir:
        for name in args.public:
            folder = Path(args.data_dir) / PUBLIC[name]
            if folder.is_dir():
                rows.append(compare(name, folder, spec))
    command = shlex.join(["python", "benchmarks/causal.py", *(argv or sys.argv[1:])])
    if not args.json:
        print(machine_line())
    for row in rows:
        row = {**row, "command": command, "git_sha": git_sha(), "machine": machine()}
        if args.json:
            print(json.dumps(row))
        else:
            print(
                f"{row['dataset']:<11} {row['recordings']:>3} recordings  offline"
                f" {row['offline_accuracy']:.3f}  causal {row['causal_accuracy']:.3f}  causal -"
                f" offline {row['difference_mean']:+.3f} ({row['difference_min']:+.3f} ..."
                f" {row['difference_max']:+.3f})"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
