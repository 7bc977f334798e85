"""``chatemg-infer``: replay a recording through a bundle as a 100 Hz stream, or read a live one.

Predicts an intent from the last window every ``--every`` steps, applies the orthosis rule
(open opens, close closes, relax holds), writes one CSV row per prediction and prints the
accuracy against the recording's labels (when it has them) and the latency per prediction.
The bundle is a folder ``chatemg-adapt`` wrote or its registered model (``models:/NAME/VERSION``
or ``models:/NAME@ALIAS``, fetched from the tracking server).

``--causal``: the recording is read without its offline median filter (raw Myo readers: with
the running DC, :mod:`chatemg.data.causal`) and every sample goes through the bundle's causal
preprocessing as it arrives, so no prediction sees a later sample. ``--lsl NAME``: instead of
a recording, the live LSL stream ``NAME`` (always causal; :mod:`chatemg.session.live`), each
prediction published on ``NAME-intent`` (intent, state and the three probabilities) and its
source sample -> published intent delay reported (``delay_ms``; ``latency_ms`` is the
classifier call's alone).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from chatemg.cli.common import add_tracking_argument, command_parser, run_command
from chatemg.cli.recording_args import add_recording_arguments, read_recording
from chatemg.data.datasets import causal_options
from chatemg.errors import ChatEMGError
from chatemg.intents import Intent
from chatemg.session.bundle import Bundle
from chatemg.session.live import run_lsl
from chatemg.session.logged import bundle_folder
from chatemg.session.patient_metrics import patient_metrics
from chatemg.session.stream import replay
from chatemg.tracking import check_reachable


def parser() -> argparse.ArgumentParser:
    p = command_parser("chatemg-infer", __doc__)
    p.add_argument("bundle", help="a folder written by chatemg-adapt, or models:/NAME/VERSION")
    add_recording_arguments(p, optional=True)
    p.add_argument(
        "--causal", action="store_true",
        help="causal preprocessing: the recording unfiltered, filtered sample by sample",
    )  # fmt: skip
    live = p.add_argument_group("live input (pylsl: pip install 'chatemg[lsl]')")
    live.add_argument("--lsl", metavar="NAME", help="read the LSL stream NAME (no RECORDING)")
    live.add_argument("--raw", action="store_true", help="the stream carries raw Myo samples")
    live.add_argument("--lsl-timeout", type=float, default=5.0, help="seconds to find / hear it")
    live.add_argument("--max-seconds", type=float, default=None, help="stop after N seconds")
    live.add_argument("--max-samples", type=int, default=None, help="stop after N samples")
    p.add_argument("--every", type=int, default=1, help="predict every N steps (default 1)")
    p.add_argument("--out", type=Path, default=Path("predictions.csv"), help="CSV to write")
    p.add_argument("--json", action="store_true", help="print one JSON summary line")
    add_tracking_argument(p)  # where a models:/ bundle is registered
    return p


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)

    def body() -> None:
        if (args.lsl is None) == (args.recording is None):
            raise ChatEMGError("name a RECORDING or --lsl NAME (one of them)")
        if args.bundle.startswith("models:/"):
            check_reachable(args.tracking_uri)
        with bundle_folder(args.tracking_uri, args.bundle) as folder:
            bundle = Bundle.load(folder)
        if args.lsl is not None:
            source = f"lsl:{args.lsl}"
            result = run_lsl(
                bundle, args.lsl, every=args.every, raw=args.raw,
                resolve_timeout=args.lsl_timeout, silence_timeout=args.lsl_timeout,
                max_seconds=args.max_seconds, max_samples=args.max_samples,
            )  # fmt: skip
        elif args.causal:
            options = causal_options(args.dataset or "chatemg_csv", median=False)
            recording = read_recording(args, **options)
            source = recording.id
            stream = bundle.stream_recipe().stream()
            result = replay(bundle, recording.envelope, recording.labels, args.every, stream)
        else:
            recording = read_recording(args)
            source = recording.id
            result = replay(bundle, recording.envelope, recording.labels, args.every)
        args.out.parent.mkdir(parents=True, exist_ok=True)
        result.predictions.to_csv(args.out, index=False)
        if result.predictions.empty:
            raise ChatEMGError(f"{source}: no prediction (fewer samples than one window)")
        felt = felt_metrics(None if args.lsl is not None else recording.labels, result.predictions)
        summary = {
            "recording": source,
            "causal": bool(args.causal or args.lsl),
            "predictions": len(result.predictions),
            "accuracy": result.accuracy,
            "latency_ms": result.latency_ms(),
            "delay_ms": result.delay_ms(),  # live input: source sample -> published intent
            **felt,
            "out": str(args.out),
        }
        if args.json:
            print(json.dumps(summary))
        else:
            accuracy = "n/a" if result.accuracy is None else f"{result.accuracy:.3f}"
            latency, delay = result.latency_ms(), summary["delay_ms"]
            delayed = ""
            if delay is not None:  # live input: source sample -> published intent
                delayed = f", delay median {delay['median']:.2f} ms (p95 {delay['p95']:.2f} ms)"
            print(
                f"{source}: {len(result.predictions)} predictions, accuracy {accuracy},"
                f" latency median {latency['median']:.2f} ms (p95 {latency['p95']:.2f} ms),"
                f" onset latency {_shown(felt['onset_latency_ms'], '.0f', ' ms')}"
                f" ({_shown(felt['missed_onsets'], 'd', '')} missed), false activations"
                f" {_shown(felt['false_activations_per_min'], '.2f', '/min')}{delayed};"
                f" wrote {args.out}"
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
