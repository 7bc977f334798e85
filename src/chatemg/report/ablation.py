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
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from chatemg import stats
from chatemg.intents import INTENTS
from chatemg.report.display import Display
from chatemg.report.document import (
    FIRST_SCREEN_WIDTH,
    GLOSSARY,
    Block,
    Cell,
    Heading,
    Image,
    Paragraph,
    Table,
)
from chatemg.report.formatting import estimate_text, format_p
from chatemg.report.plots import panel_legend, panels, save
from chatemg.report.sweep import Sweep, pairing_keys
from chatemg.stats import SIGNIFICANCE, STATS_SEED
from chatemg.tracking import NO_GENERATOR
from chatemg.verdict import decide, tally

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


def ablation_sentences(points: list[AblationPoint], display: Display) -> list[str]:
    """An ablation sweep's findings: the verdicts' tally, each classifier's lowest and highest
    point against the control, the points whose interval excludes zero, and whether any test
    ran."""
    compared = [p for p in points if p.estimate is not None]
    if not compared:
        return []
    n, control = max(int(p.n_subjects) for p in compared), control_label(points, display)
    out = [
        f"Each design choice against {control} with the same classifier, over {n} subjects:"
        f" {tally(p.verdict for p in compared)} of {len(compared)} points (margin"
        f" ±{100 * compared[0].margin:g} points)."
    ]
    parts = []
    for classifier in dict.fromkeys(p.classifier for p in compared):
        mine = sorted((p for p in compared if p.classifier == classifier), key=lambda p: p.estimate)
        low, high = mine[0], mine[-1]
        parts.append(
            f"{display.classifier(classifier)} from {point_name(low)}"
            f" {estimate_text(low, 100.0)} to {point_name(high)} {estimate_text(high, 100.0)}"
        )
    out.append(f"The shift over {control}, in points: {'; '.join(parts)}.")
    below = [p for p in compared if p.ci_high < 0]
    above = [p for p in compared if p.ci_low > 0]
    out.append(
        f"Intervals wholly below zero: {_listed(below, compared, display)}; wholly above zero:"
        f" {_listed(above, compared, display)}."
    )
    out.append(ablation_note(points))
    return out


def _listed(
    chosen: list[AblationPoint], of: list[AblationPoint], display: Display, most: int = 6
) -> str:
    """``2 of 26 (LDA a=1, RF b=2)``, or the points left out where they are fewer (``all but
    ...``), names given only while there are at most ``most`` of them."""
    text = f"{len(chosen)} of {len(of)}"
    others = [p for p in of if p not in chosen]
    named, prefix = (others, "all but ") if len(others) < len(chosen) else (chosen, "")
    if not named or len(named) > most:
        return text
    return f"{text} ({prefix}{', '.join(_labelled(p, display) for p in named)})"


def _labelled(point: AblationPoint, display: Display) -> str:
    return f"{display.classifier(point.classifier)} {point_name(point)}"


def ablation_findings(points: list[AblationPoint], folder: Path, display: Display) -> list[Block]:
    """An ablation sweep's first screen: its sentences, its figure, each point's shift over
    Self with its verdict (the accuracies and NRMSE are the details' grid)."""
    sentences_ = ablation_sentences(points, display)
    if not sentences_:
        return []
    header, body = ablation_headline_grid(points, display)
    compared = [p for p in points if p.ci_level is not None]
    control = control_label(points, display)
    caption = (
        f"Δ {control} = Hodges-Lehmann shift of the point over {control} with the same"
        " classifier, the subject the unit (percentage points), with its exact signed-rank"
        f" interval (coverage {100 * min(p.ci_level for p in compared):.0f} % or more at"
        f" {max(p.n_subjects for p in compared)} subjects); verdict by the rules in"
        f" [reports/README.md]({GLOSSARY}#verdicts). Accuracies, p-values and NRMSE in the"
        " details below."
    )
    png = save(ablation_figure(points, display), folder / "figures", "ablation")
    return [
        Paragraph(" ".join(sentences_), FIRST_SCREEN_WIDTH),
        Image(png.relative_to(folder), "Accuracy and NRMSE against each design choice"),
        Table(header, body, caption, FIRST_SCREEN_WIDTH),
    ]


def ablation_section(points: list[AblationPoint], display: Display) -> list[Block]:
    if not points:
        return []
    header, body = ablation_grid(points, display)
    control = control_label(points, display)
    caption = (
        "One design choice at a time (every other setting the sweep's baseline). Accuracy ="
        f" mean ± std over intent-inferral recordings (%, recording level); Δ {control} ="
        f" Hodges-Lehmann shift over {control} with the same classifier, the subject the unit (each"
        " subject's paired recordings averaged), percentage points, with its exact signed-rank"
        " interval (report.json: its coverage, ci_level); verdict (p Holm) = the verdict by the"
        " rules of reports/README.md, with the two-sided Wilcoxon signed-rank p-value over"
        " subjects Holm-adjusted over the table's points where they can be tested (bold <"
        " 0.05); NRMSE = mean over intents of the generated steps. " + ablation_note(points)
    )
    return [Heading("Design choices (ablation)"), Table(header, body, caption)]


def ablation_figure(points: list[AblationPoint], display: Display) -> Figure:
    """One panel per knob: accuracy per value and classifier (error bars: std over
    recordings), the references as horizontal lines (:func:`reference_styles`: Self
    (balanced) dash-dotted, Self dashed, jitter dotted), and the NRMSE of each value as grey
    bars on a right-hand axis."""
    knobs = [k for k in dict.fromkeys(p.knob for p in points) if k != REFERENCE]
    classifiers = list(dict.fromkeys(p.classifier for p in points))
    colours = {c: f"C{i}" for i, c in enumerate(classifiers)}
    references = {(p.value, p.classifier): p.accuracy for p in points if p.knob == REFERENCE}
    styles = reference_styles([p.value for p in points if p.knob == REFERENCE], display)
    figure, axes = panels(len(knobs), per_row=4)
    for ax, knob in zip(axes, knobs, strict=True):
        values = list(dict.fromkeys(p.value for p in points if p.knob == knob))
        nrmse_axis = ax.twinx()
        nrmse = [
            next((p.nrmse for p in points if (p.knob, p.value) == (knob, v) and p.nrmse), np.nan)
            for v in values
        ]
        nrmse_axis.bar(range(len(values)), nrmse, 0.5, color="lightgray", zorder=0)
        nrmse_axis.set_ylabel("NRMSE (bars)", color="gray")
        ax.set_zorder(nrmse_axis.get_zorder() + 1)
        ax.patch.set_visible(False)
        for classifier in classifiers:
            mine = {p.value: p for p in points if p.knob == knob and p.classifier == classifier}
            xs = [i for i, v in enumerate(values) if v in mine]
            label = display.classifier(classifier)
            ax.errorbar(
                xs, [100 * mine[values[i]].accuracy for i in xs],
                yerr=[100 * mine[values[i]].accuracy_std for i in xs],
                marker="o", capsize=3, color=colours[classifier], label=f"{label} synthetic",
            )  # fmt: skip
            for reference, (style, _) in styles.items():
                if (reference, classifier) in references:
                    ax.axhline(
                        100 * references[(reference, classifier)], linestyle=style,
                        color=colours[classifier], linewidth=1, label=f"{label} {reference}",
                    )  # fmt: skip
        ax.set_xticks(range(len(values)))
        ax.set_xticklabels(values)
        ax.set_xlabel(knob)
        ax.set_ylabel("query accuracy (%)")
        ax.set_title(knob, fontsize=9)
        ax.grid(axis="y", alpha=0.3)
    panel_legend(figure, axes, fontsize=9)
    lines = ", ".join(f"{LINE_NAMES[style]} {name}" for style, name in styles.values())
    figure.suptitle(
        f"Generator design choices: query accuracy (lines; {lines})\n"
        "and NRMSE of the synthetic continuations (grey bars)",
        fontsize=10,
    )
    figure.tight_layout(rect=(0, 0.6 / figure.get_figheight(), 1, 1))
    return figure


#: The line styles of an ablation's references, in their order, and how a title names them.
LINE_NAMES = {"-.": "dash-dot", "--": "dashed", ":": "dotted"}


def reference_styles(values: list[str], display: Display) -> dict[str, tuple[str, str]]:
    """Each reference value of an ablation (``conf/ablation_points.yaml``: a method's name, or
    a generator's) -> its line style and its name in the title: the control first, then the
    other methods in their order, then the generators (the value itself)."""

    def rank(value: str) -> tuple[bool, bool, int]:
        method = bool(display.block("method", value))
        return (value != display.control, not method, display.order("method", value))

    ordered = sorted(dict.fromkeys(values), key=rank)[: len(LINE_NAMES)]
    return {
        v: (style, display.label("method", v) if display.block("method", v) else v)
        for v, style in zip(ordered, LINE_NAMES, strict=False)
    }
