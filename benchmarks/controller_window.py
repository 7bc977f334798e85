"""The controller-window study (issue 50, items 2 and 4): what a shorter classifier window, a
sparser prediction stride and the controller (confidence rejection, a majority vote) cost in
accuracy and buy in onset latency, on the public recordings.

Per recording, read with the causal preprocessing (``read_dataset(causal=True)``: what
``chatemg-adapt`` trains on and a live loop streams) and split by the protocol (support = its
first motion, query = the rest): for each classifier and window length L the classifier is
trained on the support's L-step windows (every 8 steps; Self, no generator: the classifier's
window is cut from the recording, as it would be from a generator's longer one), then the
query motions, laid end to end as a device would have streamed them, pass through it with a
window ending at every step (:func:`chatemg.data.causal.streamed_envelope`: no step looks
ahead). A prediction stride s keeps every s-th of those predictions, each controller
(:mod:`chatemg.session.controller`) decides them, the orthosis rule turns the decisions into
the hand's state, and :mod:`chatemg.session.patient_metrics` measures what a patient feels.
Accuracy and balanced accuracy are the decisions' against the label of each prediction's last
step (a rejection holds the hand, as relax does, so it counts as relax). Every setting is scored
on the same steps: from the longest window's first full window on (the controller sees the
stream from its own first window). Numbers pool over a dataset's recordings (onsets: the median
of all of them; accuracies: the mean over recordings) and over every dataset run (``all``).

The session's window is chosen per classifier by :func:`choose` (the rule, stated in the
report). Writes ``report.md``, ``report.json`` and ``figures/`` into ``--out``:

    CHATEMG_DATA_DIR=/path/to/data nice -n 5 python benchmarks/controller_window.py

Measured numbers: benchmarks/controller_window.md; the report: reports/controller_window/.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import sys
import time
from dataclasses import asdict, dataclass
from datetime import UTC, datetime
from functools import partial
from pathlib import Path

import numpy as np
from hydra.utils import instantiate
from matplotlib.figure import Figure
from numpy.lib.stride_tricks import sliding_window_view

from chatemg.bench.cell import balanced_accuracy
from chatemg.cli.adapt import classifier_config
from chatemg.data.causal import streamed_envelope
from chatemg.data.datasets import read_dataset
from chatemg.errors import ChatEMGError
from chatemg.intents import Intent
from chatemg.paper import WINDOW_LENGTH, WINDOW_STRIDE
from chatemg.protocol.splits import query_regions, split_support_query
from chatemg.protocol.windows import WindowSpec
from chatemg.provenance import git_sha, machine, machine_line
from chatemg.recording import SAMPLE_RATE_HZ, Recording
from chatemg.session.controller import REJECTED, Controller
from chatemg.session.patient_metrics import PatientMetrics, orthosis_states, patient_metrics

#: the public datasets under $CHATEMG_DATA_DIR (folder names as in the shared data)
PUBLIC = {"myoarmband": "myoarmband", "ciil": "ciil"}
POOLED = "all"  # every dataset's recordings together (the real run: both public ones)


@dataclass(frozen=True)
class Setting:
    """One point of the study: the classifier's window (steps), the prediction stride (steps)
    and the controller between them and the hand."""

    window: int
    stride: int
    reject_below: float | None
    vote: int

    @property
    def controller(self) -> Controller:
        return Controller(self.reject_below, self.vote)

    def __str__(self) -> str:
        reject = "off" if self.reject_below is None else f"{self.reject_below:g}"
        return f"window {self.window}, stride {self.stride}, reject {reject}, vote {self.vote}"


@dataclass(frozen=True)
class Score:
    """One recording's numbers at one setting."""

    felt: PatientMetrics
    accuracy: float
    balanced_accuracy: float
    classifier_accuracy: float  # the classifier's own intents, before the controller
    classifier_balanced_accuracy: float


def query_stream(recording: Recording) -> tuple[np.ndarray, np.ndarray] | None:
    """The query motions end to end as a live loop would have seen them: the causal envelope
    and the labels from the first query sample to the last (None: no causal stream)."""
    streamed = streamed_envelope(recording)
    regions = query_regions(recording)
    if streamed is None or not regions:
        return None
    start, stop = regions[0][0], regions[-1][1]
    return streamed[start:stop], recording.labels[start:stop]


def score_recording(
    recording: Recording,
    make_classifier,
    window: int,
    settings: list[Setting],
    first_end: int,
) -> dict[Setting, Score]:
    """Every setting of ``window`` on one recording (module doc); ``first_end`` is the first
    step scored (the longest window's first full window)."""
    split = split_support_query(recording, WindowSpec(window, WINDOW_STRIDE))
    classifier = make_classifier().fit(split.support.x, split.support.y)
    envelope, labels = query_stream(recording)
    ends = np.arange(window - 1, len(envelope))
    windows = sliding_window_view(envelope, window, axis=0)[ends - (window - 1)]
    probabilities = classifier.predict_proba(windows.transpose(0, 2, 1))  # (n, L, 8)
    scores = {}
    for setting in settings:
        controller = setting.controller
        at = slice(None, None, setting.stride)
        steps, decisions = ends[at], controller.decide(probabilities[at])
        states = orthosis_states(decisions)
        kept = steps >= first_end
        before = states[np.flatnonzero(~kept)[-1]] if (~kept).any() else int(Intent.RELAX)
        steps, decisions, states = steps[kept], decisions[kept], states[kept]
        felt = patient_metrics(
            labels, steps, states, start_state=int(before),
            decisions=decisions, rejecting=controller.rejects,
        )  # fmt: skip
        truth = labels[steps]
        scored = truth != int(Intent.NONE)
        held = np.where(decisions == REJECTED, int(Intent.RELAX), decisions)[scored]
        intents = np.argmax(probabilities[at][kept][scored], axis=1)  # CLASSES are 0, 1, 2
        truth = truth[scored]
        scores[setting] = Score(
            felt=felt,
            accuracy=float(np.mean(held == truth)),
            balanced_accuracy=balanced_accuracy(truth, held),
            classifier_accuracy=float(np.mean(intents == truth)),
            classifier_balanced_accuracy=balanced_accuracy(truth, intents),
        )
    return scores


def usable(recording: Recording, longest: int) -> bool:
    """Whether the recording has the protocol's split at the longest window (then at every
    shorter one too) and a causal stream: every setting is scored on the same recordings."""
    try:
        split_support_query(recording, WindowSpec(longest, WINDOW_STRIDE))
    except ChatEMGError:
        return False
    return query_stream(recording) is not None


def summarise(scores: list[Score]) -> dict[str, float | int]:
    """A setting's numbers over recordings: the patient metrics pooled (the median over every
    onset), the accuracies averaged over recordings."""
    felt = PatientMetrics.pool(s.felt for s in scores).summary()
    means = {
        name: float(np.nanmean([getattr(s, name) for s in scores]))
        for name in (
            "accuracy", "balanced_accuracy", "classifier_accuracy", "classifier_balanced_accuracy"
        )
    }  # fmt: skip
    return {"recordings": len(scores), **felt, **means}


def choose(rows: list[dict], max_latency_ms: float, min_completion: float) -> dict:
    """The rule for a classifier's session setting, on its pooled (``all``) rows: among the settings
    whose median onset latency is under ``max_latency_ms`` and which reach at least
    ``min_completion`` of the onsets, the one with the highest balanced accuracy (ties: the
    shorter window, the longer stride, the smaller vote, no rejection). With none, the fastest
    setting is named with its miss. ``best`` is the highest balanced accuracy of any setting:
    what meeting the latency costs is its difference from the chosen one."""

    def key(row: dict) -> tuple:
        reject = -1.0 if row["reject_below"] is None else row["reject_below"]
        return (-row["balanced_accuracy"], row["window"], -row["stride"], row["vote"], reject)

    meeting = [
        r
        for r in rows
        if r["onset_latency_ms"] < max_latency_ms and r["completion_rate"] >= min_completion
    ]
    best = min(rows, key=key)
    fastest = min(rows, key=lambda r: (r["onset_latency_ms"], key(r)))
    chosen = min(meeting, key=key) if meeting else None
    return {
        "chosen": chosen,
        "best": best,
        "fastest": fastest,
        "meets": chosen is not None,
        "miss_ms": None if meeting else fastest["onset_latency_ms"] - max_latency_ms,
        "cost_points": 100 * (best["balanced_accuracy"] - (chosen or fastest)["balanced_accuracy"]),
    }


def pareto(rows: list[dict]) -> list[dict]:
    """The settings no other beats on both onset latency (lower) and balanced accuracy."""
    ordered = sorted(rows, key=lambda r: (r["onset_latency_ms"], -r["balanced_accuracy"]))
    front, top = [], -np.inf
    for row in ordered:
        if row["balanced_accuracy"] > top:
            front.append(row)
            top = row["balanced_accuracy"]
    return front


def controller_label(row: dict) -> str:
    reject = "" if row["reject_below"] is None else f"reject<{row['reject_below']:g}"
    vote = "" if row["vote"] == 1 else f"vote {row['vote']}"
    return " + ".join(p for p in (reject, vote) if p) or "direct"


def pareto_figure(rows: list[dict], chosen: dict[str, dict], max_latency_ms: float) -> Figure:
    """Onset latency against balanced accuracy, one point per setting, a panel per classifier:
    colour the window, marker the controller, size the stride; the Pareto front as a line,
    the latency limit dashed, the chosen setting ringed."""
    classifiers = list(dict.fromkeys(r["classifier"] for r in rows))
    windows = sorted({r["window"] for r in rows})
    strides = sorted({r["stride"] for r in rows})
    markers = dict(zip(sorted({controller_label(r) for r in rows}), "osD^v<>phX*", strict=False))
    colours = {w: f"C{i}" for i, w in enumerate(windows)}
    figure = Figure(figsize=(5.2 * len(classifiers), 4.8), layout="constrained")
    panels = figure.subplots(1, len(classifiers), squeeze=False)[0]
    for axes, name in zip(panels, classifiers, strict=True):
        mine = [r for r in rows if r["classifier"] == name and np.isfinite(r["onset_latency_ms"])]
        for r in mine:
            size = 60 / (1 + strides.index(r["stride"]))
            axes.scatter(
                r["onset_latency_ms"], 100 * r["balanced_accuracy"], s=size, alpha=0.75,
                color=colours[r["window"]], marker=markers[controller_label(r)], linewidths=0,
            )  # fmt: skip
        front = pareto(mine)
        axes.plot(
            [r["onset_latency_ms"] for r in front],
            [100 * r["balanced_accuracy"] for r in front],
            color="black", linewidth=0.8, drawstyle="steps-post", label="Pareto front",
        )  # fmt: skip
        axes.axvline(max_latency_ms, color="#c62828", linestyle="--", linewidth=0.8)
        if chosen.get(name) is not None:
            c = chosen[name]
            axes.scatter(
                c["onset_latency_ms"], 100 * c["balanced_accuracy"], s=220,
                facecolors="none", edgecolors="black", linewidths=1.4, label="chosen",
            )  # fmt: skip
        axes.set(title=name, xlabel="median onset latency (ms)", ylabel="balanced accuracy (%)")
        axes.grid(alpha=0.3)
    handles = [
        axes.scatter([], [], color=colours[w], marker="o", label=f"window {w} ({w * 10} ms)")
        for w in windows
    ] + [axes.scatter([], [], color="grey", marker=m, label=k) for k, m in markers.items()]
    figure.legend(handles=handles, loc="outside right upper", fontsize=8, frameon=False)
    figure.suptitle(
        f"Controller settings on the public recordings (marker size: stride {strides}, larger"
        f" = shorter; dashed: {max_latency_ms:g} ms)",
        fontsize=10,
    )
    return figure


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--classifiers", default="lda,lda_features", help="conf/classifier options")
    p.add_argument("--windows", default="25,50,100,256", help="window lengths (steps)")
    p.add_argument("--strides", default="1,4,8", help="prediction strides (steps)")
    p.add_argument("--reject", default="0,0.6,0.8", help="reject_below values (0: off)")
    p.add_argument("--votes", default="1,5,9", help="majority votes over k predictions")
    p.add_argument("--public", nargs="*", default=sorted(PUBLIC), help="public datasets to run")
    p.add_argument(
        "--simulated", type=int, default=0, metavar="N",
        help="instead of the public data, N simulated subjects of 3 recordings each (a check at a"
        " tiny size)",
    )  # fmt: skip
    p.add_argument("--max-latency-ms", type=float, default=300.0)
    p.add_argument("--min-completion", type=float, default=0.9)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, default=Path("reports/controller_window"))
    args = p.parse_args(argv)
    started = time.perf_counter()
    windows = sorted(int(w) for w in args.windows.split(","))
    settings = {
        w: [
            Setting(w, int(s), float(r) or None, int(v))
            for s in args.strides.split(",")
            for r in args.reject.split(",")
            for v in args.votes.split(",")
        ]
        for w in windows
    }
    datasets = read_datasets(args)
    print(machine_line(), file=sys.stderr)
    scores: dict[tuple[str, str, Setting], list[Score]] = {}
    counts = {}
    for dataset, recordings in datasets.items():
        kept = [r for r in recordings if usable(r, windows[-1])]
        counts[dataset] = {"recordings": len(kept), "left_out": len(recordings) - len(kept)}
        for name in args.classifiers.split(","):
            make = partial(instantiate, classifier_config(name, args.seed))
            for recording in kept:
                for window in windows:
                    found = score_recording(
                        recording, make, window, settings[window], windows[-1] - 1
                    )
                    for setting, score in found.items():
                        for where in (dataset, POOLED):
                            scores.setdefault((where, name, setting), []).append(score)
            print(f"{dataset} {name}: {len(kept)} recordings", file=sys.stderr)
    rows = [
        {"dataset": d, "classifier": c, **asdict(s), **summarise(found)}
        for (d, c, s), found in scores.items()
    ]
    write_report(args, argv, rows, counts, time.perf_counter() - started)
    return 0


def read_datasets(args: argparse.Namespace) -> dict[str, list[Recording]]:
    """The recordings of each dataset, read causally: the simulator's (``--simulated N``) or
    the public ones under $CHATEMG_DATA_DIR."""
    if args.simulated:
        options = {"n_subjects": args.simulated, "sessions": ("1",), "conditions": ("A",)}
        return {"simulated": list(read_dataset("simulated", causal=True, **options))}
    root = os.environ.get("CHATEMG_DATA_DIR")
    if not root:
        raise SystemExit("set CHATEMG_DATA_DIR to the public data (or run --simulated N)")
    return {
        name: list(read_dataset(name, Path(root) / PUBLIC[name], causal=True))
        for name in args.public
    }


def windows_figure(rows: list[dict], max_latency_ms: float) -> Figure:
    """Median onset latency and balanced accuracy against the window, the direct controller
    predicting at every step: a line per classifier (colour) and dataset (line style)."""
    figure = Figure(figsize=(10, 4), layout="constrained")
    latency, accuracy = figure.subplots(1, 2)
    direct = [r for r in rows if r["stride"] == 1 and r["vote"] == 1 and r["reject_below"] is None]
    classifiers = list(dict.fromkeys(r["classifier"] for r in rows))
    styles = dict(zip(dict.fromkeys(r["dataset"] for r in rows), ["--", ":", "-"], strict=False))
    for i, name in enumerate(classifiers):
        for dataset, style in styles.items():
            line = sorted((r for r in direct if (r["classifier"], r["dataset"]) == (name, dataset)),
                          key=lambda r: r["window"])  # fmt: skip
            x = [r["window"] * 1000 / SAMPLE_RATE_HZ for r in line]
            label = f"{name}, {dataset}"
            latency.plot(x, [r["onset_latency_ms"] for r in line], style, color=f"C{i}",
                         marker="o", markersize=3, label=label)  # fmt: skip
            accuracy.plot(x, [100 * r["balanced_accuracy"] for r in line], style, color=f"C{i}",
                          marker="o", markersize=3, label=label)  # fmt: skip
    latency.axhline(max_latency_ms, color="#c62828", linestyle="--", linewidth=0.8)
    latency.set(xlabel="window (ms)", ylabel="median onset latency (ms)")
    accuracy.set(xlabel="window (ms)", ylabel="balanced accuracy (%)")
    for axes in (latency, accuracy):
        axes.grid(alpha=0.3)
    accuracy.legend(fontsize=7, frameon=False)
    figure.suptitle("The window alone (direct controller, a prediction every step)", fontsize=10)
    return figure


#: Where the session's window lives, and why this study recommends rather than sets it.
SESSION_WINDOW = (
    f"chatemg-adapt gives generator and classifier one window, the generators' run's"
    f" window.length ({WINDOW_LENGTH} steps without one; chatemg.cli.window_args), and a"
    " classifier window cut from a generator's longer one is not an option of it yet, so no"
    " config holds a classifier window to change: these are recommendations, to be set by"
    " such an option (the synthetic windows' last L steps) once it exists."
)

RULE = (
    "Per classifier, among the settings (window, prediction stride, controller) whose median"
    " onset latency over every onset of the public recordings is under {max:g} ms and which"
    " reach at least {completion:.0%} of the onsets, the one with the highest balanced accuracy"
    " (mean over recordings); ties go to the shorter window, the longer stride, the smaller vote"
    " and no rejection. Where no setting qualifies, the fastest one is named with its miss."
)


def write_report(
    args: argparse.Namespace, argv: list[str] | None, rows: list[dict], counts: dict, seconds: float
) -> None:
    """report.md (findings first), report.json and figures/ in ``args.out``."""
    found = machine()
    pooled = [r for r in rows if r["dataset"] == POOLED]
    classifiers = list(dict.fromkeys(r["classifier"] for r in rows))
    choices = {
        c: choose(
            [r for r in pooled if r["classifier"] == c], args.max_latency_ms, args.min_completion
        )
        for c in classifiers
    }
    rule = RULE.format(max=args.max_latency_ms, completion=args.min_completion)
    command = ["python", "benchmarks/controller_window.py", *(argv or sys.argv[1:])]
    data = [f"$CHATEMG_DATA_DIR/{PUBLIC[d]}" for d in args.public]
    provenance = {
        "command": shlex.join(command),
        "data": "simulated" if args.simulated else ", ".join(data),
        "git_sha": git_sha(),
        "date": datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC"),
        "machine": found,
        "seconds": round(seconds, 1),
    }  # fmt: skip
    figures = args.out / "figures"
    figures.mkdir(parents=True, exist_ok=True)
    chosen = {c: choice["chosen"] or choice["fastest"] for c, choice in choices.items()}
    pareto_figure(pooled, chosen, args.max_latency_ms).savefig(figures / "pareto.png", dpi=90)
    windows_figure(rows, args.max_latency_ms).savefig(figures / "windows.png", dpi=90)
    numbers = {
        **provenance, "rule": rule, "recordings": counts, "choices": choices,
        "grid": {k: getattr(args, k) for k in ("windows", "strides", "reject", "votes", "seed")},
        "rows": rows,
    }  # fmt: skip
    (args.out / "report.json").write_text(json.dumps(_plain(numbers), indent=1) + "\n", "utf-8")
    markdown = report_markdown(
        provenance, rule, rows, counts, choices, args.max_latency_ms, machine_line(found)
    )
    (args.out / "report.md").write_text(markdown, "utf-8")
    print(f"wrote {args.out}/report.md", file=sys.stderr)


def _plain(value):
    """JSON without NaN (null) and with floats to 4 decimals."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if isinstance(value, float | np.floating):
        return None if not np.isfinite(value) else round(float(value), 4)
    if isinstance(value, np.integer):
        return int(value)
    return value


def _cells(row: dict) -> str:
    def pct(name):
        v = row[name]
        return "–" if v is None or not np.isfinite(v) else f"{100 * v:.1f}"

    def num(name, spec):
        v = row[name]
        return "–" if v is None or not np.isfinite(v) else f"{v:{spec}}"

    return (
        f"{num('onset_latency_ms', '.0f')} | {row['onsets']} | {pct('completion_rate')} |"
        f" {num('false_activations_per_min', '.1f')} | {pct('active_error')} |"
        f" {pct('instability')} | {pct('rejection_rate')} | {pct('accuracy')} |"
        f" {pct('balanced_accuracy')}"
    )


HEADER = (
    "median onset latency (ms) | onsets | completion (%) | false activations / min |"
    " active error (%) | instability (%) | rejected (%) | accuracy (%) | balanced accuracy (%)"
)


def _finding(name: str, choice: dict, limit: float) -> str:
    c = choice["chosen"] or choice["fastest"]
    best = choice["best"]
    head = f"**{name}**: {Setting(c['window'], c['stride'], c['reject_below'], c['vote'])}"
    numbers = (
        f"median onset latency {c['onset_latency_ms']:.0f} ms over {c['onsets']} onsets"
        f" ({100 * c['completion_rate']:.0f} % reached), balanced accuracy"
        f" {100 * c['balanced_accuracy']:.1f} %"
    )
    if choice["meets"]:
        cost = (
            f"the best balanced accuracy of any setting is {100 * best['balanced_accuracy']:.1f} %"
            f" ({Setting(best['window'], best['stride'], best['reject_below'], best['vote'])},"
            f" {best['onset_latency_ms']:.0f} ms): meeting {limit:g} ms costs"
            f" {choice['cost_points']:.1f} points"
        )
        return f"- {head}: {numbers}; {cost}."
    return (
        f"- {head} (no setting meets {limit:g} ms; this is the fastest): {numbers}; it misses by"
        f" {choice['miss_ms']:.0f} ms and costs {choice['cost_points']:.1f} points against the"
        f" best setting ({100 * best['balanced_accuracy']:.1f} %)."
    )


def report_markdown(
    provenance: dict,
    rule: str,
    rows: list[dict],
    counts: dict,
    choices: dict,
    limit: float,
    machine: str,
) -> str:
    """The report's text: the findings and the figure first, then the tables."""
    datasets = ", ".join(f"{d} ({c['recordings']} recordings)" for d, c in counts.items())
    lines = [
        "# Controller window: onset latency against accuracy",
        "",
        f"Command: `{provenance['command']}` (data: {provenance['data']}); git sha"
        f" {provenance['git_sha']}; {provenance['date']}; {machine};"
        f" {provenance['seconds'] / 60:.1f} min. Datasets: {datasets}. Self (support only),"
        " read causally; the study's design: benchmarks/controller_window.md.",
        "",
        "## Findings",
        "",
        "The setting each classifier's session should use, by the rule below (pooled over"
        " the datasets):",
        "",
        *(_finding(name, choice, limit) for name, choice in choices.items()),
        "",
        f"The session's window today: {SESSION_WINDOW}",
        "",
        "![Onset latency against balanced accuracy, one point per setting](figures/pareto.png)",
        "",
        f"**The rule.** {rule}",
        "",
        "## The window alone",
        "",
        "Direct controller (no rejection, no vote), a prediction every step.",
        "",
        "![Latency and balanced accuracy against the window](figures/windows.png)",
        "",
        f"| dataset | classifier | window | {HEADER} |",
        "|---" * (3 + HEADER.count("|") + 1) + "|",
    ]
    direct = [r for r in rows if r["stride"] == 1 and r["vote"] == 1 and r["reject_below"] is None]
    for r in sorted(direct, key=lambda r: (r["dataset"] != POOLED, r["dataset"], r["classifier"])):
        lines.append(f"| {r['dataset']} | {r['classifier']} | {r['window']} | {_cells(r)} |")
    lines += [
        "",
        "## The stride and the controller at each chosen window",
        "",
        "Pooled over the datasets.",
        "",
        f"| classifier | stride | reject below | vote | {HEADER} |",
        "|---" * (4 + HEADER.count("|") + 1) + "|",
    ]
    for name, choice in choices.items():
        window = (choice["chosen"] or choice["fastest"])["window"]
        for r in rows:
            if (r["dataset"], r["classifier"], r["window"]) == (POOLED, name, window):
                reject = "off" if r["reject_below"] is None else f"{r['reject_below']:g}"
                lines.append(f"| {name} | {r['stride']} | {reject} | {r['vote']} | {_cells(r)} |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    sys.exit(main())
