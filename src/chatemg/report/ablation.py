"""The ablation section: query accuracy and NRMSE against each generator design choice.

An ablation sweep (``experiment=ablation``) runs one design choice at a time, the points of
``conf/ablation_points.yaml`` (``+ablation=<knob>_<value>``), and every run carries
``ablation_knob`` and ``ablation_value`` tags. Runs of the knob ``reference`` (Self (balanced),
Self, jitter) are the baselines every other point is read against: each point is compared with
the control, Self (balanced) of the same classifier (the reference of a method without a
generator first in order, Self, in sweeps that did not run it), with the subject as the unit
(Hodges-Lehmann shift over the subjects' mean differences, its exact signed-rank interval,
two-sided signed-rank p-value and equivalence p-value each Holm-adjusted over the table's
points, and the verdict they give by :mod:`chatemg.verdict`), the paper's unpaired rank-sum
p-value beside it. An ablation has few subjects and many points: where the smallest Holm value
the points can reach (:func:`chatemg.stats.smallest_holm`) is not below the significance level,
no test is run at all and the points are estimates with intervals ("not testable"), which the
table says.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from chatemg import stats
from chatemg.intents import INTENTS
from chatemg.report.display import Display
from chatemg.report.sweep import Sweep
from chatemg.report.tables import (
    SIGNIFICANCE,
    STATS_SEED,
    Cell,
    format_p,
    pairing_keys,
)
from chatemg.tracking import NO_GENERATOR
from chatemg.verdict import decide

#: The knob whose values (``conf/ablation_points.yaml``: a method's name, or a generator's)
#: are what every other point is read against.
REFERENCE = "reference"
#: The fields of a point compared with Self (all None for the Self reference itself).
COMPARED = (
    "n_subjects", "estimate", "ci_low", "ci_high", "ci_level", "mean_difference", "p_floor",
    "holm_floor", "tested", "p_over_self", "p_signed_rank", "p_ranksum", "p_signed_rank_less",
    "p_two_sided", "margin", "p_equivalence", "p_equivalence_holm", "verdict",
)  # fmt: skip
#: The p-values of a point, dropped where its family cannot reject (no test is run).
P_VALUES = (
    "p_over_self", "p_signed_rank", "p_ranksum", "p_signed_rank_less", "p_two_sided",
)  # fmt: skip


@dataclass(frozen=True)
class AblationPoint:
    """One run of an ablation sweep: a knob's value with one classifier."""

    knob: str
    value: str
    classifier: str
    run_id: str
    control: str  # the reference value compared with (the control method's name, _control)
    accuracy: float  # recording level: mean over intent-inferral recordings
    accuracy_std: float
    nrmse: float | None  # mean over intents (None for runs without synthetic data)
    # against Self with the same classifier, over subjects (None for the Self reference):
    n_subjects: int | None
    estimate: float | None  # Hodges-Lehmann shift, point - Self
    ci_low: float | None  # its exact signed-rank interval
    ci_high: float | None
    ci_level: float | None  # the interval's exact coverage
    mean_difference: float | None  # mean over subjects
    p_floor: float | None  # smallest attainable p at n_subjects
    holm_floor: float | None  # smallest attainable Holm value over the table's points
    tested: bool | None  # whether that floor (two-sided) is below the significance level
    # tested only: the two-sided signed-rank p Holm-adjusted over the points, the one-sided
    # ones unadjusted (> 0, < 0), the two-sided unadjusted, the paper's rank-sum
    p_over_self: float | None
    p_signed_rank: float | None
    p_ranksum: float | None
    p_signed_rank_less: float | None
    p_two_sided: float | None
    margin: float | None  # the equivalence test's
    p_equivalence: float | None
    p_equivalence_holm: float | None  # over the points, where that family can reject
    verdict: str | None


def ablation_points(sweep: Sweep, margin: float = stats.MARGIN) -> list[AblationPoint]:
    """Every tagged run of the sweep, knobs in the sweep's order, values in natural order;
    equivalence read at ``margin``."""
    runs = sweep.runs[sweep.runs["ablation_knob"] != ""]
    if runs.empty:
        return []
    keys = ["subject", *pairing_keys(sweep.recordings)]
    accuracies = {
        run_id: group.set_index(keys)["accuracy"]
        for run_id, group in sweep.recordings.groupby("run_id")
    }
    control = _control(runs[runs["ablation_knob"] == REFERENCE], sweep.display)
    selfs = {
        run["classifier"]: accuracies[run["run_id"]]
        for _, run in runs.iterrows()
        if (run["ablation_knob"], run["ablation_value"]) == (REFERENCE, control)
    }
    fields = []
    for _, run in runs.iterrows():  # rows keep the metrics' names ("metrics.nrmse/open")
        values = accuracies[run["run_id"]]
        is_self = (run["ablation_knob"], run["ablation_value"]) == (REFERENCE, control)
        baseline = selfs.get(run["classifier"])
        point = {
            "knob": run["ablation_knob"],
            "value": run["ablation_value"],
            "classifier": run["classifier"],
            "run_id": run["run_id"],
            "control": control,
            "accuracy": float(values.mean()),
            "accuracy_std": float(values.std(ddof=0)),
            "nrmse": _mean_nrmse(run),
        }
        if not is_self and baseline is not None:
            point |= _against_self(values, baseline, margin)
        fields.append(point)
    holm_verdicts([f for f in fields if "estimate" in f])
    points = [AblationPoint(**(dict.fromkeys(COMPARED) | f)) for f in fields]
    knobs = list(dict.fromkeys(p.knob for p in points))
    return sorted(points, key=lambda p: (knobs.index(p.knob), value_order(p.value), p.classifier))


def _control(references: pd.DataFrame, display: Display) -> str:
    """The reference value the points are compared with: the suite's control (Self
    (balanced): synthetic windows add as many per intent, so a gain over Self alone may be
    only the balance), else, in sweeps from before it was a point, the reference of the first
    method in order that takes no generator (Self)."""
    baselines = references[references["generator"] == NO_GENERATOR]
    ranked = sorted(
        zip(baselines["method"], baselines["ablation_value"], strict=True),
        key=lambda pair: (pair[0] != display.control, display.order("method", pair[0])),
    )
    return str(ranked[0][1]) if ranked else str(display.control)


def _against_self(values: pd.Series, baseline: pd.Series, margin: float) -> dict[str, object]:
    """A point against Self, the subject the unit (the p-values kept until the family is
    known to be able to reject), the paper's rank-sum over recordings beside."""
    pairs = stats.pair_by_subject(values, baseline)
    ranksum = stats.ranksum_greater(values.to_numpy(float), baseline.to_numpy(float))
    return compare_with_self(pairs.synthetic, pairs.baseline, margin) | {"p_ranksum": ranksum}


def compare_with_self(
    synthetic: np.ndarray, baseline: np.ndarray, margin: float
) -> dict[str, object]:
    """Paired per-subject accuracies against Self's: the fields :func:`holm_verdicts` reads."""
    paired = stats.paired_comparison(synthetic, baseline, STATS_SEED, margin)
    return {
        "n_subjects": paired.n_subjects,
        "estimate": paired.estimate,
        "ci_low": paired.ci_low,
        "ci_high": paired.ci_high,
        "ci_level": paired.ci_level,
        "mean_difference": paired.mean_difference,
        "p_floor": paired.p_floor,
        "p_signed_rank": paired.p_signed_rank,
        "p_signed_rank_less": paired.p_signed_rank_less,
        "p_two_sided": paired.p_two_sided,
        "margin": margin,
        "p_equivalence": paired.p_equivalence,
    }


def holm_verdicts(compared: list[dict[str, object]]) -> None:
    """Holm over the compared points where their family can reject; else drop every p-value:
    a test that cannot reject is not run (the points stay estimates with intervals)."""
    n, m = max((int(f["n_subjects"]) for f in compared), default=0), len(compared)
    floor = stats.smallest_holm(n, m, sides=2)
    tested = bool(compared) and stats.can_reject(n, m, sides=2)
    equivalence = bool(compared) and stats.can_reject(n, m)
    adjusted = stats.holm(np.array([f["p_two_sided"] for f in compared]))
    adjusted_equivalence = stats.holm(np.array([f["p_equivalence"] for f in compared]))
    for point, p, e in zip(compared, adjusted, adjusted_equivalence, strict=True):
        point |= {"holm_floor": floor, "tested": tested, "p_over_self": float(p)}
        point |= {"p_equivalence_holm": float(e) if equivalence else None}
        point["verdict"] = str(
            decide(
                float(p) if tested else None, point["p_signed_rank"],
                point["p_signed_rank_less"], float(e) if equivalence else None,
            )
        )  # fmt: skip
        if not tested:
            point |= dict.fromkeys(P_VALUES)
        if not equivalence:
            point["p_equivalence"] = None


def ablation_note(points: list[AblationPoint]) -> str:
    """One line: the smallest attainable p at the points' n and Holm value over them, and,
    where that cannot reject, that no test was run and why."""
    compared = [p for p in points if p.n_subjects is not None]
    if not compared:
        return "No point has a Self reference to be compared with."
    n = max(int(p.n_subjects) for p in compared)
    floor, smallest = float(compared[0].holm_floor), stats.smallest_signed_rank_p(n)
    text = (
        f"Smallest attainable p at this n ({n} subjects): {format_p(smallest)} (two-sided"
        f" {format_p(2 * smallest)}); smallest attainable two-sided Holm value over the"
        f" {len(compared)} points: {format_p(floor)}"
    )
    if compared[0].tested:
        return text + "."
    return (
        text + f" >= {SIGNIFICANCE}, so no test is run: whatever the data, none could reject;"
        " the points are estimates with their intervals."
    )


def value_order(value: str) -> tuple[int, float, str]:
    """Numbers ascending, then words ("none" last): 50 < 200 < none, off < on, cpu < large."""
    try:
        return (0, float(value), "")
    except ValueError:
        return (2 if value == "none" else 1, 0.0, value)


def ablation_grid(
    points: list[AblationPoint], display: Display
) -> tuple[list[str], list[list[Cell]]]:
    """Rows knob x value; per classifier the accuracy (%), the shift over Self with its
    interval, and its Holm-adjusted p where the points are tested; the NRMSE."""
    classifiers = list(dict.fromkeys(p.classifier for p in points))
    header = ["Knob", "Value"]
    for classifier in classifiers:
        label = display.classifier(classifier)
        header += [
            f"{label} accuracy", f"{label} Δ {control_label(points, display)} [CI]",
            f"{label} verdict (p Holm)",
        ]  # fmt: skip
    header.append("NRMSE")
    body = []
    for knob, value in dict.fromkeys((p.knob, p.value) for p in points):
        row = [Cell(knob), Cell(value)]
        same = [p for p in points if (p.knob, p.value) == (knob, value)]
        for classifier in classifiers:
            point = next((p for p in same if p.classifier == classifier), None)
            row += _point_cells(point)
        nrmse = next((p.nrmse for p in same if p.nrmse is not None), None)
        row.append(Cell("–" if nrmse is None else f"{nrmse:.3f}"))
        body.append(row)
    return header, body


def _point_cells(point: AblationPoint | None) -> list[Cell]:
    """Accuracy, shift over Self [interval] and the verdict with its two-sided Holm value of
    one point (none where not tested)."""
    if point is None:
        return [Cell("–")] * 3
    accuracy = Cell(f"{100 * point.accuracy:.1f} ± {100 * point.accuracy_std:.1f}")
    if point.estimate is None:
        return [accuracy, Cell("–"), Cell("–")]
    shift = f"{100 * point.estimate:+.1f} [{100 * point.ci_low:+.1f}, {100 * point.ci_high:+.1f}]"
    p = point.p_over_self
    verdict = point.verdict if p is None else f"{point.verdict} ({format_p(p)})"
    return [accuracy, Cell(shift), Cell(verdict, bold=p is not None and p < SIGNIFICANCE)]


def ablation_summary(points: list[AblationPoint]) -> list[dict[str, object]]:
    """report.json's ``summary`` of an ablation sweep: each point compared with Self, per
    classifier, with its verdict (the Self reference itself is no entry)."""
    fields = ("knob", "value", "classifier", "n_subjects", "estimate", "ci_low", "ci_high")
    return [
        {"name": point_name(p), "baseline": p.control} | {f: getattr(p, f) for f in fields}
        | {"margin": p.margin, "verdict": p.verdict}
        for p in points
        if p.estimate is not None
    ]  # fmt: skip


def control_label(points: list[AblationPoint], display: Display) -> str:
    """The short label of what the points are compared with (a reference value is the name
    of the method it runs)."""
    control = points[0].control if points else display.control
    return display.short("method", control) if control else display.control_short


def point_name(point: AblationPoint) -> str:
    return f"{point.knob}={point.value}"


def ablation_headline_grid(
    points: list[AblationPoint], display: Display
) -> tuple[list[str], list[list[Cell]]]:
    """The first screen's table: one row per compared point, per classifier its shift over
    Self [interval] and verdict (accuracies and NRMSE are the details' grid)."""
    compared = [p for p in points if p.estimate is not None]
    classifiers = list(dict.fromkeys(p.classifier for p in compared))
    header = ["Point"]
    for classifier in classifiers:
        label = display.classifier(classifier)
        header += [f"{label} Δ {control_label(points, display)} [CI]", f"{label} verdict"]
    body = []
    for name in dict.fromkeys(point_name(p) for p in compared):
        row = [Cell(name)]
        for classifier in classifiers:
            point = next(
                (p for p in compared if (point_name(p), p.classifier) == (name, classifier)), None
            )
            row += [Cell("–")] * 2 if point is None else _point_cells(point)[1:]
        body.append(row)
    return header, body


def _mean_nrmse(run: pd.Series) -> float | None:
    values = [run.get(f"metrics.nrmse/{intent.label}") for intent in INTENTS]
    values = [float(v) for v in values if v is not None and pd.notna(v)]
    return float(np.mean(values)) if values else None
