"""The report's own figures, drawn from its tables: accuracy per method, NRMSE per intent,
accuracy and NRMSE against each design choice of an ablation sweep, and the forest plot of the
paired comparisons.

Saved as PNG (Markdown, HTML) and PDF (papers). Drawn on bare ``matplotlib.figure.Figure``
objects: no pyplot, so no global backend state when a sweep writes its report.
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure
from PIL import Image

from chatemg.intents import INTENTS
from chatemg.report.ablation import REFERENCE, AblationPoint
from chatemg.report.display import Display
from chatemg.report.findings import Difference, Finding
from chatemg.report.tables import (
    AccuracyTable,
    CombinedRow,
    QualityRow,
    in_brackets,
    variant_text,
)
from chatemg.stats import CombinedComparison, PairedComparison


def accuracy_figure(tables: list[AccuracyTable]) -> Figure:
    """One panel per table: bars = average over subjects, error bars = std of subject means."""
    figure, axes = _panels(len(tables))
    methods = list(dict.fromkeys(r.method for t in tables for r in t.rows))
    colours = {r.method: r.colour for t in tables for r in t.rows}
    for ax, table in zip(axes, tables, strict=False):
        classifiers = list(dict.fromkeys(r.classifier for r in table.rows))
        width = 0.8 / len(methods)
        for j, method in enumerate(methods):
            xs, heights, errors = [], [], []
            for i, classifier in enumerate(classifiers):
                row = next(
                    (r for r in table.rows if r.classifier == classifier and r.method == method),
                    None,
                )
                if row is not None:
                    means = np.array(list(row.subject_mean.values()))
                    xs.append(i - 0.4 + width * (j + 0.5))
                    heights.append(100 * row.average)
                    errors.append(100 * means.std())
            ax.bar(xs, heights, width, yerr=errors, capsize=2, color=colours[method], label=method)
        ax.set_xticks(range(len(classifiers)))
        ax.set_xticklabels([table.display.classifier(c) for c in classifiers])
        ax.set_ylim(0, 100)
        ax.set_ylabel("query accuracy (%)")
        kind = "simulated" if table.simulated else "real"
        ax.set_title(
            f"{table.scenario} ({table.dataset}, {kind}){_variant_lines(table.variant)}", fontsize=9
        )
        ax.grid(axis="y", alpha=0.3)
    legend = {}
    for ax in axes:
        legend.update(zip(*reversed(ax.get_legend_handles_labels()), strict=True))
    figure.legend(
        list(legend.values()),
        list(legend),
        loc="lower center",
        ncol=min(len(methods), 6),
        fontsize=9,
    )
    figure.suptitle(
        "Query accuracy: average over subjects (error bars: std of subject means)", fontsize=10
    )
    figure.tight_layout(rect=(0, 0.6 / figure.get_figheight(), 1, 1))
    return figure


def quality_figure(rows: list[QualityRow], display: Display) -> Figure:
    """One panel per (dataset, scenario): each generator's energy score per intent beside the
    three baselines (persistence, random walk, nearest training continuation)."""
    panels = list(dict.fromkeys((r.dataset, r.scenario, r.variant) for r in rows))
    figure, axes = _panels(len(panels))
    baselines = (
        ("persistence", "energy_persistence", "//"),
        ("random walk", "energy_random_walk", ".."),
        ("nearest", "energy_nearest", "xx"),
    )
    for ax, (dataset, scenario, variant) in zip(axes, panels, strict=False):
        group = [
            r for r in rows if (r.dataset, r.scenario, r.variant) == (dataset, scenario, variant)
        ]
        series = [(r.generator, r, "energy", None) for r in group]
        series += [(name, group[0], metric, hatch) for name, metric, hatch in baselines]
        width = 0.8 / len(series)
        for j, (name, row, metric, hatch) in enumerate(series):
            xs = [i - 0.4 + width * (j + 0.5) for i in range(len(INTENTS))]
            heights = [row.get(metric, intent.label) for intent in INTENTS]
            colour = "lightgray" if hatch else display.colour("generator", name)
            label = name if hatch else display.label("generator", name)
            ax.bar(xs, heights, width, color=colour, hatch=hatch, edgecolor="black", label=label)
        ax.set_xticks(range(len(INTENTS)))
        ax.set_xticklabels([intent.label for intent in INTENTS])
        ax.set_ylabel("energy score of the generated steps")
        ax.set_title(f"{scenario} ({dataset}){_variant_lines(variant)}", fontsize=9)
        ax.grid(axis="y", alpha=0.3)
        ax.legend(fontsize=7)
    figure.suptitle(
        "Energy score of completions of real query prompts (lower is better)", fontsize=10
    )
    figure.tight_layout()
    return figure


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
    figure, axes = _panels(len(knobs), per_row=4)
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
    _panel_legend(figure, axes, fontsize=9)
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


def forest_figure(rows: list[CombinedRow], display: Display) -> Figure:
    """The paired comparisons as a forest plot (MOABB's meta-analysis plot, per comparison).

    One panel per (variant, synthetic method), one line per (classifier, baseline): the
    Hodges-Lehmann shift in accuracy over subjects (synthetic - baseline, percentage points)
    and its exact signed-rank interval in each table (one marker per scenario/dataset) and
    combined over the tables with disjoint recordings (black diamond; the line's label
    carries its p-value: Holm-adjusted for a primary comparison).
    """
    panels = list(dict.fromkeys((r.simulated, r.variant, r.synthetic) for r in rows))
    places = list(dict.fromkeys(where for r in rows for where in r.per_table))
    markers = "osv^<>Dph*"
    step = 1 / (len(places) + 2)  # a line's height, shared by its tables and the combination
    figure, axes = _panels(len(panels), per_row=2)
    for ax, (simulated, variant, synthetic) in zip(axes, panels, strict=True):
        mine = [
            r
            for r in rows
            if (r.simulated, r.variant, r.synthetic) == (simulated, variant, synthetic)
        ]
        for y, row in enumerate(mine):
            for j, where in enumerate(places):
                c = row.per_table.get(where)
                if c is not None:
                    ax.errorbar(
                        100 * c.estimate, y + (j + 1) * step, xerr=_interval(c),
                        fmt=markers[j % len(markers)], color=f"C{j % 10}", capsize=2,
                        markersize=4, label=where,
                    )  # fmt: skip
            c = row.combined
            ax.errorbar(
                100 * c.estimate, y + (len(places) + 1) * step, xerr=_interval(c),
                fmt="D", color="black", capsize=3, markersize=6, label="combined",
            )  # fmt: skip
        ax.set_yticks([y + 0.5 for y in range(len(mine))])
        ax.set_yticklabels(
            [f"{display.classifier(r.classifier)} vs {r.baseline}\n({_p_label(r)})" for r in mine],
            fontsize=8,
        )
        ax.set_ylim(len(mine), 0)
        for y in range(1, len(mine)):
            ax.axhline(y, color="lightgray", linewidth=0.5)
        ax.axvline(0, color="gray", linewidth=1)
        ax.set_xlabel(f"{synthetic} - baseline: query accuracy (pp), HL shift, exact CI")
        kind = "SIMULATED" if simulated else "real"
        ax.set_title(f"{synthetic} ({kind} data){_variant_lines(variant)}", fontsize=9)
        ax.grid(axis="x", alpha=0.3)
    _panel_legend(figure, axes, fontsize=8)
    figure.suptitle(
        "Paired comparisons over subjects per scenario/dataset and combined over disjoint"
        " recordings (Stouffer, weights sqrt(subjects))",
        fontsize=10,
    )
    figure.tight_layout(rect=(0, 0.6 / figure.get_figheight(), 1, 1))
    return figure


def headline_figure(rows: list[Finding], combined: list[CombinedRow], display: Display) -> Figure:
    """The headline as a forest plot: ChatEMG - Self (balanced) per headline row (accuracy,
    and balanced accuracy where logged), with its 95 % interval, the margin shaded, each line
    labelled with its verdict; and per classifier the combination over independent tables
    (black diamond)."""
    lines: list[tuple[str, PairedComparison | CombinedComparison | Difference, str]] = []
    for f in rows:
        where = f"{f.scenario}/{f.dataset}" + in_brackets(f.variant)
        label = f"{display.classifier(f.classifier)} {where}"
        lines.append((label, f.accuracy, f.accuracy.verdict))
    for r in combined:  # a combination of one table is that table's line again
        if r.pooled and (r.synthetic, r.baseline, r.metric, r.variant) == (
            rows[0].synthetic if rows else "", display.control_label, "accuracy", "",
        ):  # fmt: skip
            label = f"{display.classifier(r.classifier)} combined"
            lines.append((label, r.combined, str(r.verdict)))
    figure = Figure(figsize=(7.5, 0.9 + 0.32 * max(len(lines), 1)))
    ax = figure.add_subplot()
    margin = 100 * (rows[0].margin if rows else 0.0)
    ax.axvspan(-margin, margin, color="lightgray", alpha=0.5, label=f"margin ±{margin:g}")
    for y, (label, c, verdict) in enumerate(lines):
        pooled = label.endswith("combined")
        ax.errorbar(
            100 * c.estimate, y, xerr=_interval(c), fmt="D" if pooled else "o",
            color="black" if pooled else VERDICT_COLOURS.get(verdict, "gray"), capsize=3,
            markersize=6 if pooled else 4,
        )  # fmt: skip
        balanced = next(
            (f.balanced for f in rows if not pooled and f.balanced is not None and
             f.accuracy is c),
            None,
        )  # fmt: skip
        if balanced is not None:
            ax.errorbar(
                100 * balanced.estimate, y + 0.3, xerr=_interval(balanced), fmt="s",
                color=VERDICT_COLOURS.get(balanced.verdict, "gray"), capsize=2, markersize=3,
                alpha=0.6,
            )  # fmt: skip
    ax.set_yticks(range(len(lines)))
    ax.set_yticklabels([f"{label}: {verdict}" for label, _, verdict in lines], fontsize=8)
    ax.set_ylim(len(lines) - 0.4, -0.6)
    ax.axvline(0, color="gray", linewidth=1)
    ax.set_xlabel(
        f"ChatEMG - {display.control_label}: accuracy (pp), HL shift, 95 % CI (squares:"
        " balanced accuracy)",
        fontsize=8,
    )
    ax.grid(axis="x", alpha=0.3)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    figure.tight_layout()
    return figure


#: A verdict's colour in the headline figure.
VERDICT_COLOURS = {
    "helps": "tab:green", "hurts": "tab:red", "equivalent": "tab:blue",
    "inconclusive": "tab:orange", "not testable": "gray",
}  # fmt: skip


def _interval(c: PairedComparison | CombinedComparison | Difference) -> list[list[float]]:
    """A comparison's interval as errorbar's ``xerr`` (percentage points either side)."""
    return [[100 * (c.estimate - c.ci_low)], [100 * (c.ci_high - c.estimate)]]


def _p_label(row: CombinedRow) -> str:
    """``hurts, p Holm 0.01`` (primary), ``p 0.03`` (secondary, two-sided) or ``no test``."""
    if not row.tested:
        return "no test"
    if row.p_holm is not None:
        return f"{row.verdict}, p Holm {row.p_holm:.2g}"
    return f"p {row.combined.p_two_sided:.2g}"


def _panels(n: int, per_row: int = 3) -> tuple[Figure, list]:
    """A figure of ``n`` panels, at most ``per_row`` a row (and 0.6 in below for a legend)."""
    columns = min(n, per_row)
    rows = -(-n // columns)
    figure = Figure(figsize=(max(6.0, 4.6 * columns), 4.2 * rows + 0.6))
    axes = figure.subplots(rows, columns, squeeze=False).ravel()
    for ax in axes[n:]:
        ax.set_visible(False)
    return figure, list(axes[:n])


def _panel_legend(figure: Figure, axes: Any, fontsize: int) -> None:
    """One legend below all panels, each label once (panels share their series)."""
    handles = {}
    for ax in axes:
        handles.update(zip(*reversed(ax.get_legend_handles_labels()), strict=True))
    figure.legend(
        list(handles.values()), list(handles), loc="lower center", ncol=6, fontsize=fontsize
    )


def save(figure: Figure, folder: Path, stem: str) -> Path:
    """``<stem>.png`` in ``folder`` (a summary figure a repository can afford); its path.

    Stored with a 256-colour palette: a plot has a few flat colours and their anti-aliased
    edges, which the palette keeps to the eye, at ~1/3 of a true-colour PNG's bytes (git keeps
    every regenerated version of every committed report)."""
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=120)
    return save_palette_png(Image.open(buffer), folder, stem)


def save_palette_png(image: Image.Image, folder: Path, stem: str) -> Path:
    """``image`` as ``<stem>.png`` in ``folder`` with a 256-colour palette (see :func:`save`)."""
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{stem}.png"
    palette = image.convert("RGB").quantize(256, method=Image.Quantize.FASTOCTREE)
    palette.save(path, format="PNG", optimize=True)
    return path


def _variant_lines(variant: str) -> str:
    """A variant ("scenario.query=..., scenario.support_seconds=...") as short title lines.

    Panels sit side by side: one override per line, without the group prefix, keeps their
    titles from running into each other.
    """
    return "".join(f"\n{part}" for part in variant_text(variant).split(", ") if part)
