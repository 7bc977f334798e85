"""The ablation section: query accuracy and NRMSE against each generator design choice.

An ablation sweep (``experiment=ablation``) runs one design choice at a time from
``conf/ablation/<knob>_<value>.yaml``, and every run carries ``ablation_knob`` and
``ablation_value`` tags. Runs of the knob ``reference`` (Self, jitter) are the baselines every
other point is read against: each point has the one-sided Wilcoxon rank-sum p-value that its
per-recording accuracies exceed Self's with the same classifier.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from chatemg.intents import INTENTS
from chatemg.report.sweep import Sweep
from chatemg.report.tables import CLASSIFIER_LABELS, SIGNIFICANCE, Cell, format_p
from chatemg.stats import ranksum_greater

REFERENCE = "reference"


@dataclass(frozen=True)
class AblationPoint:
    """One run of an ablation sweep: a knob's value with one classifier."""

    knob: str
    value: str
    classifier: str
    run_id: str
    accuracy: float  # mean over intent-inferral recordings
    accuracy_std: float
    nrmse: float | None  # mean over intents (None for runs without synthetic data)
    p_over_self: float | None  # None for the Self reference itself


def ablation_points(sweep: Sweep) -> list[AblationPoint]:
    """Every tagged run of the sweep, knobs in the sweep's order, values in natural order."""
    runs = sweep.runs[sweep.runs["ablation_knob"] != ""]
    if runs.empty:
        return []
    results = sweep.recordings.groupby("run_id")["accuracy"]
    accuracies = {run_id: group.to_numpy(float) for run_id, group in results}
    selfs = {
        run["classifier"]: accuracies[run["run_id"]]
        for _, run in runs.iterrows()
        if (run["ablation_knob"], run["ablation_value"]) == (REFERENCE, "self")
    }
    points = []
    for _, run in runs.iterrows():  # rows keep the metrics' names ("metrics.nrmse/open")
        values = accuracies[run["run_id"]]
        is_self = (run["ablation_knob"], run["ablation_value"]) == (REFERENCE, "self")
        baseline = selfs.get(run["classifier"])
        points.append(
            AblationPoint(
                knob=run["ablation_knob"],
                value=run["ablation_value"],
                classifier=run["classifier"],
                run_id=run["run_id"],
                accuracy=float(values.mean()),
                accuracy_std=float(values.std()),
                nrmse=_mean_nrmse(run),
                p_over_self=None
                if is_self or baseline is None
                else ranksum_greater(values, baseline),
            )
        )
    knobs = list(dict.fromkeys(p.knob for p in points))
    return sorted(points, key=lambda p: (knobs.index(p.knob), value_order(p.value), p.classifier))


def value_order(value: str) -> tuple[int, float, str]:
    """Numbers ascending, then words ("none" last): 50 < 200 < none, off < on, cpu < large."""
    try:
        return (0, float(value), "")
    except ValueError:
        return (2 if value == "none" else 1, 0.0, value)


def ablation_grid(points: list[AblationPoint]) -> tuple[list[str], list[list[Cell]]]:
    """Rows knob x value; per classifier the accuracy (%) with its p over Self; the NRMSE."""
    classifiers = list(dict.fromkeys(p.classifier for p in points))
    header = ["Knob", "Value"]
    for classifier in classifiers:
        label = CLASSIFIER_LABELS.get(classifier, classifier)
        header += [f"{label} accuracy", f"{label} p (> Self)"]
    header.append("NRMSE")
    body = []
    for knob, value in dict.fromkeys((p.knob, p.value) for p in points):
        row = [Cell(knob), Cell(value)]
        same = [p for p in points if (p.knob, p.value) == (knob, value)]
        for classifier in classifiers:
            point = next((p for p in same if p.classifier == classifier), None)
            if point is None:
                row += [Cell("–"), Cell("–")]
                continue
            row.append(Cell(f"{100 * point.accuracy:.1f} ± {100 * point.accuracy_std:.1f}"))
            p = point.p_over_self
            row.append(Cell("–") if p is None else Cell(format_p(p), bold=p < SIGNIFICANCE))
        nrmse = next((p.nrmse for p in same if p.nrmse is not None), None)
        row.append(Cell("–" if nrmse is None else f"{nrmse:.3f}"))
        body.append(row)
    return header, body


def _mean_nrmse(run: pd.Series) -> float | None:
    values = [run.get(f"metrics.nrmse/{intent.label}") for intent in INTENTS]
    values = [float(v) for v in values if v is not None and pd.notna(v)]
    return float(np.mean(values)) if values else None
