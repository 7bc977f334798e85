"""``chatemg-infer``: replay a recording through a bundle as a 100 Hz stream, or read a live one.

Predicts an intent from the last window every ``--every`` steps, passes it through the
bundle's controller (confidence rejection and a majority vote, :mod:`chatemg.session.controller`;
``--reject-below`` and ``--vote`` override it), applies the orthosis rule (open opens, close
closes, anything else holds), writes one CSV row per prediction and prints the accuracy against
the recording's labels (when it has them), what a patient feels
(:mod:`chatemg.session.patient_metrics`) and the latency per prediction; ``--plot`` draws the
session (:mod:`chatemg.session.view`). The bundle is a folder ``chatemg-adapt`` wrote or its
registered model (``models:/NAME/VERSION`` or ``models:/NAME@ALIAS``, fetched from the
tracking server).

A replay is causal, as a live loop is: the recording is read without its offline median filter
(raw Myo readers: with the running DC, :mod:`chatemg.data.causal`) and every sample goes
through the bundle's causal preprocessing as it arrives, so no prediction sees a later sample
and a recording cut short predicts as its first part did. ``--offline-lookahead`` replays the
recording as the readers preprocess it offline instead (the centred median filter sees 40 ms
ahead; raw Myo: the whole file's DC), to compare with offline accuracies, never to stand for a
live loop. ``--lsl NAME``: instead of a recording, the live LSL stream ``NAME`` (always causal;
:mod:`chatemg.session.live`), each prediction published on ``NAME-intent`` (intent, state and
the three probabilities) and its source sample -> published intent delay reported
(``delay_ms``; ``latency_ms`` is the classifier call's alone).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd

from chatemg.cli.common import add_tracking_argument, command_parser, run_command
from chatemg.cli.recording_args import add_recording_arguments, read_recording
from chatemg.data.datasets import causal_options
from chatemg.errors import ChatEMGError
from chatemg.intents import Intent
from chatemg.session.bundle import Bundle
from chatemg.session.controller import Controller
from chatemg.session.live import run_lsl
from chatemg.session.logged import bundle_folder
from chatemg.session.patient_metrics import NAN_SUMMARY, patient_metrics
from chatemg.session.stream import replay
from chatemg.tracking import check_reachable


def parser() -> argparse.ArgumentParser:
    p = command_parser("chatemg-infer", __doc__)
    p.add_argument("bundle", help="a folder written by chatemg-adapt, or models:/NAME/VERSION")
    add_recording_arguments(p, optional=True)
    mode = p.add_mutually_exclusive_group()
    mode.add_argument(
        "--offline-lookahead", action="store_true",
        help="replay the recording as preprocessed offline: each prediction sees 40 ms ahead"
        " (raw Myo: the whole file's DC), so no live loop does as well",
    )  # fmt: skip
    mode.add_argument(
        "--causal", action="store_true",
        help="past samples only, filtered sample by sample (the default, named for scripts)",
    )  # fmt: skip
    control = p.add_argument_group("controller (default: the bundle's)")
    control.add_argument(
        "--reject-below", type=float, metavar="P",
        help="hold the hand when the classifier's confidence is below P (0: reject nothing)",
    )  # fmt: skip
    control.add_argument(
        "--vote", type=int, metavar="K", help="decide by the majority of the last K predictions"
    )
    live = p.add_argument_group("live input (pylsl: pip install 'chatemg[lsl]')")
    live.add_argument("--lsl", metavar="NAME", help="read the LSL stream NAME (no RECORDING)")
    live.add_argument("--raw", action="store_true", help="the stream carries raw Myo samples")
    live.add_argument("--lsl-timeout", type=float, default=5.0, help="seconds to find / hear it")
    live.add_argument("--max-seconds", type=float, default=None, help="stop after N seconds")
    live.add_argument("--max-samples", type=int, default=None, help="stop after N samples")
    p.add_argument("--every", type=int, default=1, help="predict every N steps (default 1)")
    p.add_argument("--out", type=Path, default=Path("predictions.csv"), help="CSV to write")
    p.add_argument("--json", action="store_true", help="print one JSON summary line")
    p.add_argument(
        "--plot", type=Path, metavar="PNG",
        help="write a timeline of cues, decisions, confidence and orthosis state",
    )  # fmt: skip
    add_tracking_argument(p)  # where a models:/ bundle is registered
    return p


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)

    def body() -> None:
        if (args.lsl is None) == (args.recording is None):
            raise ChatEMGError("name a RECORDING or --lsl NAME (one of them)")
        if args.lsl is not None and args.offline_lookahead:
            raise ChatEMGError("--offline-lookahead replays a RECORDING; a live stream is causal")
        if args.bundle.startswith("models:/"):
            check_reachable(args.tracking_uri)
        with bundle_folder(args.tracking_uri, args.bundle) as folder:
            bundle = Bundle.load(folder)
        bundle = replace(bundle, controller=controller_of(args, bundle.controller))
        labels = None
        if args.lsl is not None:
            source = f"lsl:{args.lsl}"
            result = run_lsl(
                bundle, args.lsl, every=args.every, raw=args.raw,
                resolve_timeout=args.lsl_timeout, silence_timeout=args.lsl_timeout,
                max_seconds=args.max_seconds, max_samples=args.max_samples,
            )  # fmt: skip
        else:
            if args.offline_lookahead:
                recording, stream = read_recording(args), None
            else:
                options = causal_options(args.dataset or "chatemg_csv", median=False)
                recording = read_recording(args, **options)
                stream = bundle.stream_recipe().stream()
            source, labels = recording.id, recording.labels
            result = replay(bundle, recording.envelope, labels, args.every, stream)
        args.out.parent.mkdir(parents=True, exist_ok=True)
        result.predictions.to_csv(args.out, index=False)
        if result.predictions.empty:
            raise ChatEMGError(f"{source}: no prediction (fewer samples than one window)")
        felt = felt_metrics(labels, result.predictions, bundle.controller.rejects)
        summary = {
            "recording": source,
            "causal": not args.offline_lookahead,
            "controller": bundle.controller.params(),
            "predictions": len(result.predictions),
            "accuracy": result.accuracy,
            "latency_ms": result.latency_ms(),
            "delay_ms": result.delay_ms(),  # live input: source sample -> published intent
            **felt,
            "out": str(args.out),
        }
        if args.plot is not None:  # matplotlib only for a picture
            from chatemg.session.view import session_figure, write_session_view

            title = f"{source}: {bundle.classifier_name}, {felt_line(felt)}"
            figure = session_figure(
                result.predictions, labels, title, bundle.controller.reject_below
            )
            summary["plot"] = str(write_session_view(args.plot, figure))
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
                f" {felt_line(felt)}{delayed}; wrote {args.out}"
            )

    return run_command("chatemg-infer", body)


def controller_of(args: argparse.Namespace, bundled: Controller) -> Controller:
    """The bundle's controller with ``--reject-below`` and ``--vote`` in place of its own."""
    reject_below = bundled.reject_below if args.reject_below is None else args.reject_below
    try:
        return Controller(reject_below or None, bundled.vote if args.vote is None else args.vote)
    except ValueError as exc:
        raise ChatEMGError(f"--reject-below / --vote: {exc}") from None


def felt_metrics(
    labels: np.ndarray | None, predictions: pd.DataFrame, rejecting: bool
) -> dict[str, float | int | None]:
    """What a patient feels of the replay (docs/sessions.md, "What a patient feels"): onset
    latency, missed onsets and false activations, onsets and completion rate, active error,
    instability, transition accuracy and (``rejecting``) the rejection rate; None each where
    the recording has no labels or there is nothing to measure."""
    if labels is None or not (labels != int(Intent.NONE)).any():
        return dict.fromkeys(NAN_SUMMARY)
    metrics = patient_metrics(
        labels, predictions["step"].to_numpy(), predictions["state"].to_numpy(),
        decisions=predictions["decision"].to_numpy(), rejecting=rejecting,
    ).summary()  # fmt: skip
    return {k: None if isinstance(v, float) and math.isnan(v) else v for k, v in metrics.items()}


def felt_line(felt: dict[str, float | int | None]) -> str:
    """The felt metrics in one line of text (the summary line, the plot's title)."""
    line = (
        f"onset latency {_shown(felt['onset_latency_ms'], '.0f', ' ms')}"
        f" ({_shown(felt['missed_onsets'], 'd', '')} missed), false activations"
        f" {_shown(felt['false_activations_per_min'], '.2f', '/min')}, active error"
        f" {_shown(felt['active_error'], '.3f', '')}, instability"
        f" {_shown(felt['instability'], '.3f', '')}, transition accuracy"
        f" {_shown(felt['transition_accuracy'], '.2f', '')}"
    )
    if felt["rejection_rate"] is not None:
        line += f", rejected {felt['rejection_rate']:.1%}"
    return line


def _shown(value: float | int | None, spec: str, unit: str) -> str:
    return "n/a" if value is None else f"{value:{spec}}{unit}"


if __name__ == "__main__":
    sys.exit(main())
