"""The report's own figures, drawn from its tables: accuracy per method and NRMSE per intent.

Saved as PNG (Markdown, HTML) and PDF (papers). Drawn on bare ``matplotlib.figure.Figure``
objects: no pyplot, so no global backend state when a sweep writes its report.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from chatemg.intents import INTENTS
from chatemg.report.tables import (
    CLASSIFIER_LABELS,
    AccuracyTable,
    NrmseRow,
    method_label,
)


def accuracy_figure(tables: list[AccuracyTable]) -> Figure:
    """One panel per table: bars = average over subjects, error bars = std of subject means."""
    figure, axes = _panels(len(tables))
    methods = list(dict.fromkeys(r.method for t in tables for r in t.rows))
    colours = {m: f"C{i}" for i, m in enumerate(methods)}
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
        ax.set_xticklabels([CLASSIFIER_LABELS.get(c, c) for c in classifiers])
        ax.set_ylim(0, 100)
        ax.set_ylabel("query accuracy (%)")
        kind = "simulated" if table.simulated else "real"
        variant = f"\n{table.variant}" if table.variant else ""
        ax.set_title(f"{table.scenario} ({table.dataset}, {kind}){variant}", fontsize=9)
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


def nrmse_figure(rows: list[NrmseRow]) -> Figure:
    """One panel per (dataset, scenario): each generator's NRMSE per intent and persistence's."""
    panels = list(dict.fromkeys((r.dataset, r.scenario, r.variant) for r in rows))
    figure, axes = _panels(len(panels))
    for ax, (dataset, scenario, variant) in zip(axes, panels, strict=False):
        group = [
            r for r in rows if (r.dataset, r.scenario, r.variant) == (dataset, scenario, variant)
        ]
        series = [(method_label("synthetic", r.generator), r.nrmse) for r in group]
        series.append(("persistence", group[0].persistence))
        width = 0.8 / len(series)
        for j, (name, values) in enumerate(series):
            xs = [i - 0.4 + width * (j + 0.5) for i in range(len(INTENTS))]
            heights = [values.get(intent.label, np.nan) for intent in INTENTS]
            hatch = "//" if name == "persistence" else None
            colour = "lightgray" if name == "persistence" else f"C{j}"
            ax.bar(xs, heights, width, color=colour, hatch=hatch, edgecolor="black", label=name)
        ax.set_xticks(range(len(INTENTS)))
        ax.set_xticklabels([intent.label for intent in INTENTS])
        ax.set_ylabel("NRMSE of the generated steps")
        ax.set_title(f"{scenario} ({dataset})" + (f"\n{variant}" if variant else ""), fontsize=9)
        ax.grid(axis="y", alpha=0.3)
        ax.legend(fontsize=8)
    figure.suptitle("NRMSE of continuations of real query prompts (lower is better)", fontsize=10)
    figure.tight_layout()
    return figure


def _panels(n: int, per_row: int = 3) -> tuple[Figure, list]:
    """A figure of ``n`` panels, at most ``per_row`` a row (and 0.6 in below for a legend)."""
    columns = min(n, per_row)
    rows = -(-n // columns)
    figure = Figure(figsize=(max(6.0, 4.6 * columns), 4.2 * rows + 0.6))
    axes = figure.subplots(rows, columns, squeeze=False).ravel()
    for ax in axes[n:]:
        ax.set_visible(False)
    return figure, list(axes[:n])


def save(figure: Figure, folder: Path, stem: str) -> Path:
    """``<stem>.png`` and ``<stem>.pdf`` in ``folder``; returns the PNG's path."""
    folder.mkdir(parents=True, exist_ok=True)
    figure.savefig(folder / f"{stem}.png", dpi=120)
    figure.savefig(folder / f"{stem}.pdf")
    return folder / f"{stem}.png"
