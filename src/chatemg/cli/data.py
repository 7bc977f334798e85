"""``chatemg-data``: what a user runs first on their data.

``inspect`` lists what chatemg sees in a dataset - one line (or JSON object) per recording
with its metadata, motions, samples per intent and single-intent ("pure") windows per intent
(256 steps, stride 8, inside its motions) - so a wrong layout, a missing label or an
unexpected metadata value shows up before any benchmark runs. ``folds`` shows which
recordings each fold of a scenario trains on and infers on.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence

from chatemg.cli.common import command_parser, run_command
from chatemg.data.datasets import DATASETS, read_dataset
from chatemg.errors import ChatEMGError
from chatemg.intents import INTENTS
from chatemg.paper import WINDOW_LENGTH, WINDOW_STRIDE
from chatemg.protocol.dataset_scenarios import scenario_for
from chatemg.protocol.scenarios import make_folds
from chatemg.protocol.windows import Windows, WindowSpec, extract_windows
from chatemg.recording import RecordingSet

PROG = "chatemg-data"


def build_parser() -> argparse.ArgumentParser:
    parser = command_parser(PROG, __doc__)
    commands = parser.add_subparsers(dest="command", required=True)
    for name, help_text in (
        ("inspect", "list the recordings of a dataset"),
        ("folds", "list the folds of a scenario"),
    ):
        sub = commands.add_parser(name, help=help_text)
        sub.add_argument("dataset", choices=sorted(DATASETS), help="dataset reader")
        sub.add_argument("root", nargs="?", help="dataset folder (not needed for 'simulated')")
        sub.add_argument("--json", action="store_true", help="print one JSON object")
        sub.add_argument(
            "--no-stitch", action="store_true", help="keep per-gesture files apart (public sets)"
        )
        if name == "folds":
            sub.add_argument("--scenario", required=True, help="condition, session or subject")
    return parser


def inspect_rows(recordings: RecordingSet) -> list[dict[str, object]]:
    """The ``inspect`` record of each recording (the JSON schema of ``--json``)."""
    return [
        {
            "id": r.id,
            "subject": r.subject,
            "session": r.session,
            "condition": r.condition,
            "n_samples": r.n_samples,
            "n_motions": r.n_motions,
            "samples_per_intent": r.samples_per_intent(),
            "pure_windows": _per_intent(extract_windows(r, r.motions, PURE_WINDOWS)),
        }
        for r in recordings
    ]


#: The windows ``inspect`` counts as pure: the protocol's, holding a single intent.
PURE_WINDOWS = WindowSpec(WINDOW_LENGTH, WINDOW_STRIDE, single_intent=True)


def _per_intent(windows: Windows) -> dict[str, int]:
    return {intent.label: int((windows.y == intent).sum()) for intent in INTENTS}


def _print_inspect(recordings: RecordingSet, as_json: bool) -> None:
    rows = inspect_rows(recordings)
    if as_json:
        print(json.dumps({"simulated": recordings.simulated, "recordings": rows}))
        return
    header = (
        "id", "subject", "session", "condition", "samples", "motions", "relax/open/close",
        "pure windows",
    )  # fmt: skip
    lines = [header] + [
        (
            str(r["id"]),
            str(r["subject"]),
            str(r["session"]),
            str(r["condition"]),
            str(r["n_samples"]),
            str(r["n_motions"]),
            "/".join(str(v) for v in r["samples_per_intent"].values()),
            "/".join(str(v) for v in r["pure_windows"].values()),
        )
        for r in rows
    ]
    widths = [max(len(line[i]) for line in lines) for i in range(len(header))]
    for line in lines:
        print("  ".join(cell.ljust(w) for cell, w in zip(line, widths, strict=True)).rstrip())
    kind = "simulated" if recordings.simulated else "real"
    print(f"{len(rows)} {kind} recordings, {len({r['subject'] for r in rows})} subjects")


def _print_folds(recordings: RecordingSet, dataset: str, scenario: str, as_json: bool) -> None:
    folds = make_folds(recordings, scenario_for(dataset, scenario))
    if as_json:
        print(json.dumps({"folds": [f.__dict__ for f in folds]}, default=list))
        return
    for fold in folds:
        print(
            f"{fold.scenario}/{fold.name}: {len(fold.train_ids)} training recordings,"
            f" {len(fold.infer_ids)} intent-inferral: {', '.join(fold.infer_ids)}"
        )


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)

    def body() -> None:
        if args.no_stitch and not DATASETS[args.dataset].stitches:
            raise ChatEMGError(f"--no-stitch: dataset {args.dataset!r} has no stitched motions")
        options = {"stitch": False} if args.no_stitch else {}
        recordings = read_dataset(args.dataset, args.root, **options)
        if args.command == "inspect":
            _print_inspect(recordings, args.json)
        else:
            _print_folds(recordings, args.dataset, args.scenario, args.json)

    return run_command(PROG, body)


if __name__ == "__main__":
    sys.exit(main())
