"""The ablation section: query accuracy and NRMSE against each generator design choice.

An ablation sweep (``experiment=ablation``) runs one design choice at a time, the points of
``conf/ablation_points.yaml`` (``+ablation=<knob>_<value>``), and every run carries
``ablation_knob`` and ``ablation_value`` tags. Runs of the knob ``reference`` (Self, jitter)
are the baselines every other point is read against: each point is compared with Self of the
same classifier, paired over the recordings both were scored on (mean difference, bootstrap
95 % interval, one-sided signed-rank p-value, Holm-adjusted over the table's points), the
paper's unpaired rank-sum p-value beside it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from chatemg.intents import INTENTS
from chatemg.report.sweep import Sweep
from chatemg.report.tables import (
    CLASSIFIER_LABELS,
    SIGNIFICANCE,
    STATS_SEED,
    Cell,
    format_p,
    pairing_keys,
)
from chatemg.stats import holm, paired_comparison, ranksum_greater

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
    # against Self with the same classifier (None for the Self reference itself):
    p_over_self: float | None  # paired signed-rank, Holm-adjusted over the table's points
    p_signed_rank: float | None  # the same, unadjusted
    p_ranksum: float | None  # the paper's unpaired rank-sum test
    mean_difference: float | None  # point - Self, over the paired recordings
    ci_low: float | None  # its bootstrap 95 % interval
    ci_high: float | None


def ablation_points(sweep: Sweep) -> list[AblationPoint]:
    """Every tagged run of the sweep, knobs in the sweep's order, values in natural order."""
    runs = sweep.runs[sweep.runs["ablation_knob"] != ""]
    if runs.empty:
        return []
    keys = pairing_keys(sweep.recordings)
    accuracies = {
        run_id: group.set_index(keys)["accuracy"]
        for run_id, group in sweep.recordings.groupby("run_id")
    }
    selfs = {
        run["classifier"]: accuracies[run["run_id"]]
        for _, run in runs.iterrows()
        if (run["ablation_knob"], run["ablation_value"]) == (REFERENCE, "self")
    }
    fields = []
    for _, run in runs.iterrows():  # rows keep the metrics' names ("metrics.nrmse/open")
        values = accuracies[run["run_id"]]
        is_self = (run["ablation_knob"], run["ablation_value"]) == (REFERENCE, "self")
        baseline = selfs.get(run["classifier"])
        point = {
            "knob": run["ablation_knob"],
            "value": run["ablation_value"],
            "classifier": run["classifier"],
            "run_id": run["run_id"],
            "accuracy": float(values.mean()),
            "accuracy_std": float(values.std(ddof=0)),
            "nrmse": _mean_nrmse(run),
        }
        if not is_self and baseline is not None:
            both = pd.concat([values, baseline], axis=1, join="inner").to_numpy(float)
            paired = paired_comparison(both[:, 0], both[:, 1], STATS_SEED)
            point |= {
                "p_signed_rank": paired.p_signed_rank,
                "p_ranksum": ranksum_greater(values.to_numpy(float), baseline.to_numpy(float)),
                "mean_difference": paired.mean_difference,
                "ci_low": paired.ci_low,
                "ci_high": paired.ci_high,
            }
        fields.append(point)
    compared = [f for f in fields if "p_signed_rank" in f]
    for point, p in zip(
        compared, holm(np.array([f["p_signed_rank"] for f in compared])), strict=True
    ):
        point["p_over_self"] = float(p)
    empty = dict.fromkeys(
        ("p_over_self", "p_signed_rank", "p_ranksum", "mean_difference", "ci_low", "ci_high")
    )
    points = [AblationPoint(**(empty | f)) for f in fields]
    knobs = list(dict.fromkeys(p.knob for p in points))
    return sorted(points, key=lambda p: (knobs.index(p.knob), value_order(p.value), p.classifier))


def value_order(value: str) -> tuple[int, float, str]:
    """Numbers ascending, then words ("none" last): 50 < 200 < none, off < on, cpu < large."""
    try:
        return (0, float(value), "")
    except ValueError:
        return (2 if value == "none" else 1, 0.0, value)


def ablation_grid(points: list[AblationPoint]) -> tuple[list[str], list[list[Cell]]]:
    """Rows knob x value; per classifier the accuracy (%) with its Holm-adjusted paired p over
    Self; the NRMSE."""
    classifiers = list(dict.fromkeys(p.classifier for p in points))
    header = ["Knob", "Value"]
    for classifier in classifiers:
        label = CLASSIFIER_LABELS.get(classifier, classifier)
        header += [f"{label} accuracy", f"{label} p Holm (> Self)"]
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
