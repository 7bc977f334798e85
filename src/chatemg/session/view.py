"""A session at a glance: what the patient was cued, what the controller decided, how sure the
classifier was, and where the hand went.

A therapist beside the patient cannot read a CSV of predictions, and the summary's numbers
(onset latency, false activations, ...) say how often something went wrong, not when. One PNG
(``chatemg-infer --plot``) puts four rows on one time axis: the cue (the labels, as bands), the
controller's decisions (one dot per prediction; rejections on a row of their own), the
classifier's confidence (with the rejection threshold), and the orthosis state (as bands, so
it reads against the cue above it). Drawn on a bare :class:`matplotlib.figure.Figure` (the Agg
canvas: no display, no pyplot state), as the report's figures are.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.figure import Figure
from matplotlib.patches import Patch

from chatemg.intents import INTENTS, Intent
from chatemg.recording import SAMPLE_RATE_HZ
from chatemg.session.controller import REJECTED

#: One colour per intent, the same in every row.
COLOURS = {int(Intent.RELAX): "#9e9e9e", int(Intent.OPEN): "#2e7d32", int(Intent.CLOSE): "#1565c0"}
REJECTED_COLOUR = "#c62828"


def session_figure(
    predictions: pd.DataFrame,
    labels: np.ndarray | None,
    title: str,
    reject_below: float | None = None,
) -> Figure:
    """The four-row timeline (module doc) of a stream's ``predictions``
    (:data:`chatemg.session.stream.COLUMNS`) and its ``labels`` per step (None: a live stream,
    no cue)."""
    figure = Figure(figsize=(12, 6.4), layout="constrained")
    cue, decided, sure, hand = figure.subplots(
        4, 1, sharex=True, gridspec_kw={"height_ratios": [0.6, 1.6, 1.2, 0.6]}
    )
    steps = predictions["step"].to_numpy()
    end = max(len(labels) if labels is not None else 0, int(steps[-1]) + 1 if len(steps) else 0)
    if labels is not None and (np.asarray(labels) != int(Intent.NONE)).any():
        _bands(cue, np.asarray(labels))
    else:
        cue.text(0.5, 0.5, "no cue (unlabelled stream)", ha="center", va="center",
                 transform=cue.transAxes, color="#616161")  # fmt: skip
    _row(cue, "cue")

    time = predictions["time_s"].to_numpy()
    decisions = predictions["decision"].to_numpy()
    for code, colour in COLOURS.items():
        chosen = decisions == code
        decided.scatter(time[chosen], decisions[chosen], s=6, color=colour, linewidths=0)
    rejected = decisions == REJECTED
    decided.scatter(time[rejected], decisions[rejected], s=10, marker="x", color=REJECTED_COLOUR)
    levels = [REJECTED, *(int(i) for i in INTENTS)]
    decided.set_yticks(levels, ["rejected", *(i.label for i in INTENTS)])
    decided.set_ylim(REJECTED - 0.6, int(Intent.CLOSE) + 0.6)
    decided.set_ylabel("decision")

    sure.plot(time, predictions["confidence"], color="#424242", linewidth=0.8)
    if reject_below is not None:
        sure.axhline(reject_below, color=REJECTED_COLOUR, linestyle="--", linewidth=1)
        sure.text(time[0], reject_below, f" reject below {reject_below:g}", va="bottom",
                  color=REJECTED_COLOUR, fontsize=8)  # fmt: skip
    sure.set_ylim(0, 1.05)
    sure.set_ylabel("confidence")

    if len(steps):
        held = np.full(end, int(Intent.RELAX))
        for step, stop, state in zip(steps, [*steps[1:], end], predictions["state"], strict=True):
            held[step:stop] = state
        held[: steps[0]] = int(Intent.NONE)  # before the first window: no state yet
        _bands(hand, held)
    _row(hand, "orthosis")
    hand.set_xlim(0, end / SAMPLE_RATE_HZ)
    hand.set_xlabel("time (s)")
    for axes in (decided, sure):
        axes.grid(axis="y", color="#eeeeee")
    figure.suptitle(title, fontsize=10)
    figure.legend(
        handles=[Patch(color=COLOURS[int(i)], label=i.label) for i in INTENTS]
        + [Patch(color=REJECTED_COLOUR, label="rejected")],
        loc="outside lower center", ncols=4, fontsize=8, frameon=False,
    )  # fmt: skip
    return figure


def write_session_view(path: Path, figure: Figure) -> Path:
    """Save ``figure`` as a PNG at ``path`` (its folder made)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, format="png", dpi=110)
    return path


def _bands(axes, values: np.ndarray) -> None:
    """One coloured band per run of an intent in ``values`` (per step); ``none`` left blank."""
    cuts = np.flatnonzero(np.diff(values)) + 1
    starts, stops = np.concatenate([[0], cuts]), np.concatenate([cuts, [len(values)]])
    for code, colour in COLOURS.items():
        runs = [
            (a / SAMPLE_RATE_HZ, (b - a) / SAMPLE_RATE_HZ)
            for a, b in zip(starts, stops, strict=True)
            if values[a] == code
        ]
        axes.broken_barh(runs, (0, 1), facecolors=colour, alpha=0.85)


def _row(axes, name: str) -> None:
    axes.set_ylim(0, 1)
    axes.set_yticks([])
    axes.set_ylabel(name, rotation=0, ha="right", va="center")
