"""``chatemg-infer``: replay a recording through a bundle as a 100 Hz stream.

Predicts an intent from the last window every ``--every`` steps, applies the orthosis rule
(open opens, close closes, relax holds), writes one CSV row per prediction and prints the
accuracy against the recording's labels (when it has them) and the latency per prediction.
The bundle is a folder ``chatemg-adapt`` wrote or its registered model (``models:/NAME/VERSION``
or ``models:/NAME@ALIAS``, fetched from the tracking server).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from chatemg.cli.common import add_tracking_argument, command_parser, run_command
from chatemg.cli.recording_args import add_recording_arguments, read_recording
from chatemg.intents import Intent
from chatemg.session.bundle import Bundle
from chatemg.session.logged import bundle_folder
from chatemg.session.patient_metrics import patient_metrics
from chatemg.session.stream import replay
from chatemg.tracking import check_reachable


def parser() -> argparse.ArgumentParser:
    p = command_parser("chatemg-infer", __doc__)
    p.add_argument("bundle", help="a folder written by chatemg-adapt, or models:/NAME/VERSION")
    add_recording_arguments(p)
    p.add_argument("--every", type=int, default=1, help="predict every N steps (default 1)")
    p.add_argument("--out", type=Path, default=Path("predictions.csv"), help="CSV to write")
    p.add_argument("--json", action="store_true", help="print one JSON summary line")
    add_tracking_argument(p)  # where a models:/ bundle is registered
    return p


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)

    def body() -> None:
        if args.bundle.startswith("models:/"):
            check_reachable(args.tracking_uri)
        with bundle_folder(args.tracking_uri, args.bundle) as folder:
            bundle = Bundle.load(folder)
        recording = read_recording(args)
        result = replay(bundle, recording.envelope, recording.labels, args.every)
        args.out.parent.mkdir(parents=True, exist_ok=True)
        result.predictions.to_csv(args.out, index=False)
        felt = felt_metrics(recording.labels, result.predictions)
        summary = {
            "recording": recording.id,
            "predictions": len(result.predictions),
            "accuracy": result.accuracy,
            "latency_ms": result.latency_ms(),
            **felt,
            "out": str(args.out),
        }
        if args.json:
            print(json.dumps(summary))
        else:
            accuracy = "n/a" if result.accuracy is None else f"{result.accuracy:.3f}"
            latency = result.latency_ms()
            print(
                f"{recording.id}: {len(result.predictions)} predictions, accuracy {accuracy},"
                f" latency median {latency['median']:.2f} ms (p95 {latency['p95']:.2f} ms),"
                f" onset latency {_shown(felt['onset_latency_ms'], '.0f', ' ms')}"
                f" ({_shown(felt['missed_onsets'], 'd', '')} missed), false activations"
                f" {_shown(felt['false_activations_per_min'], '.2f', '/min')}; wrote {args.out}"
            )

    return run_command("chatemg-infer", body)


def felt_metrics(labels, predictions) -> dict[str, float | int | None]:
    """``onset_latency_ms``, ``missed_onsets`` and ``false_activations_per_min`` of the replay
    (docs/sessions.md, "What a patient feels"); None each where the recording has no labels or
    there is nothing to measure."""
    if labels is None or not (labels != int(Intent.NONE)).any():
        return dict.fromkeys(("onset_latency_ms", "missed_onsets", "false_activations_per_min"))
    metrics = patient_metrics(
        labels, predictions["step"].to_numpy(), predictions["state"].to_numpy()
    ).summary()
    return {k: None if isinstance(v, float) and math.isnan(v) else v for k, v in metrics.items()}


def _shown(value: float | int | None, spec: str, unit: str) -> str:
    return "n/a" if value is None else f"{value:{spec}}{unit}"


if __name__ == "__main__":
    sys.exit(main())
