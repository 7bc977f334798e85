"""The quality of a sweep's generators, beside baselines that learn nothing: rows, section
and figure.

One row per (dataset, scenario, variant, generator): the quality metrics its synthetic runs
logged per intent (:data:`chatemg.tracking.QUALITY_METRICS`,
:data:`chatemg.tracking.DISCRIMINATIVE_METRICS`; a generator's seeds averaged), each beside
the trivial generators scored on the same prompts (persistence, a random walk of real changes,
the nearest training continuation: their labels and colours are their own display blocks),
and the downstream controls TSTR and TRTR per classifier.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from chatemg.intents import INTENTS
from chatemg.report.display import Display
from chatemg.report.document import APPENDIX, Block, Cell, Heading, Image, Table
from chatemg.report.formatting import in_brackets
from chatemg.report.plots import panels, save, variant_lines
from chatemg.report.sweep import Sweep, seed_column
from chatemg.tracking import CONTROLS, DISCRIMINATIVE_METRICS, NO_GENERATOR, QUALITY_METRICS


@dataclass(frozen=True)
class QualityRow:
    """One generator's quality per intent in one scenario, its baselines beside it.

    ``values[metric][intent]`` for the metrics of :data:`chatemg.tracking.QUALITY_METRICS`
    and :data:`chatemg.tracking.DISCRIMINATIVE_METRICS` the run logged; ``tstr`` and ``trtr``
    the query accuracy of each classifier trained on N synthetic windows and on N real support
    windows, ``tstr_real`` (oracle split only) on N held-out real single-intent windows,
    ``{classifier: accuracy}`` over the generator's runs that logged them; the ``_pure``
    twins are the same classifiers on the single-intent query windows.
    """

    dataset: str
    scenario: str
    variant: str
    generator: str
    run_id: str
    values: dict[str, dict[str, float]]
    tstr: dict[str, float]
    trtr: dict[str, float]
    tstr_real: dict[str, float] = field(default_factory=dict)
    tstr_pure: dict[str, float] = field(default_factory=dict)
    trtr_pure: dict[str, float] = field(default_factory=dict)
    tstr_real_pure: dict[str, float] = field(default_factory=dict)

    def get(self, metric: str, intent: str) -> float:
        """The value, NaN when the run did not log it."""
        return self.values.get(metric, {}).get(intent, float("nan"))


def quality_rows(sweep: Sweep) -> list[QualityRow]:
    """Per (dataset, scenario, variant, generator): the metrics of its synthetic runs, the
    mean over generator seeds (one run per seed).

    Every classifier of a sweep scores the same cached generator of a seed on the same
    windows, so the synthetic runs of one generator and seed carry the same quality; the row
    names the first run. TSTR and TRTR depend on the classifier: they come from each
    classifier's run.
    """
    runs = sweep.runs[sweep.runs["generator"] != NO_GENERATOR].sort_values("run_name")
    rows = []
    keys = ["dataset", "scenario", "variant", "generator"]
    for (dataset, scenario, variant, generator), group in runs.groupby(keys, sort=True):
        run = group.iloc[0]
        per_seed = group[~seed_column(group).duplicated().to_numpy()]
        values: dict[str, dict[str, float]] = {}
        for metric in (*QUALITY_METRICS.values(), *DISCRIMINATIVE_METRICS):
            for intent in INTENTS:
                key = f"metrics.{metric}/{intent.label}"
                if key in per_seed and per_seed[key].notna().any():
                    values.setdefault(metric, {})[intent.label] = float(per_seed[key].mean())
        controls = {name: _by_classifier(group, f"metrics.{name}") for name in CONTROLS}
        if values:
            rows.append(
                QualityRow(dataset, scenario, variant, generator, run["run_id"], values, **controls)
            )
    return rows


def _by_classifier(runs: pd.DataFrame, column: str) -> dict[str, float]:
    """``{classifier: value}`` of the runs that logged ``column`` (the first run of each)."""
    if column not in runs:
        return {}
    logged = runs[runs[column].notna()].drop_duplicates("classifier")
    return {str(c): float(v) for c, v in zip(logged["classifier"], logged[column], strict=True)}


#: The trivial generators every quality metric is scored beside on the same prompts, by their
#: config names, which the baselines' metrics end with (``energy_persistence``): a column or a
#: bar of a baseline is named by that generator's display block.
BASELINES = ("persistence", "random_walk", "nearest")
#: (column, metric, baselines it is compared with: bold when below every one of them); a
#: baseline's column is its name here followed by the generator's label (``E Persistence``)
QUALITY_COLUMNS = (
    ("NLL", "nll", ("nll_floor", "nll_floor_momentum")),
    ("NLL floor", "nll_floor", ()),
    ("NLL momentum", "nll_floor_momentum", ()),
    ("Energy", "energy", ("energy_persistence", "energy_random_walk")),
    ("E", "energy_persistence", ()),
    ("E", "energy_random_walk", ()),
    ("E", "energy_nearest", ()),
    ("NRMSE", "nrmse", ()),
    ("NRMSE", "nrmse_persistence", ()),
    (
        "Discr.",
        "discriminative_accuracy",
        ("discriminative_accuracy_persistence", "discriminative_accuracy_random_walk"),
    ),
    ("D floor", "discriminative_floor", ()),
    ("D", "discriminative_accuracy_persistence", ()),
    ("D", "discriminative_accuracy_random_walk", ()),
)


def baseline_of(metric: str) -> str | None:
    """The trivial generator a baseline's metric scores (``energy_random_walk`` ->
    ``random_walk``), None for a metric of the row's own generator."""
    return next((g for g in BASELINES if metric.endswith(f"_{g}")), None)


def column_header(name: str, metric: str, display: Display) -> str:
    """A quality column's header: ``name``, and a baseline's generator label after it."""
    baseline = baseline_of(metric)
    return f"{name} {display.label('generator', baseline)}" if baseline else name


def _percent(value: float | None) -> str:
    """An accuracy as a percentage, "–" when there is none."""
    return "–" if value is None else f"{100 * value:.1f}"


def quality_grid(rows: list[QualityRow], display: Display) -> tuple[list[str], list[list[Cell]]]:
    """Header and body of the quality table: one line per (generator, intent); a variant's
    generator is named with its overrides (an ablation sweep's knobs all run "ChatEMG"). The
    last columns are TSTR / TRTR (%), one per classifier of the sweep."""
    header = ["Dataset", "Scenario", "Generator", "Intent"]
    header += [column_header(name, metric, display) for name, metric, _ in QUALITY_COLUMNS]
    logged = {c for row in rows for c in (*row.tstr, *row.trtr)}
    classifiers = sorted(logged, key=display.classifier_rank)
    header += [f"TSTR / TRTR {display.classifier(c)}" for c in classifiers]
    real = [c for c in classifiers if any(c in row.tstr_real_pure for row in rows)]
    header += [f"TSTR / real, single-intent {display.classifier(c)}" for c in real]
    body = []
    for row in rows:
        for intent in INTENTS:
            if not any(intent.label in v for v in row.values.values()):
                continue
            cells = [
                Cell(row.dataset),
                Cell(row.scenario),
                Cell(display.label("generator", row.generator) + in_brackets(row.variant)),
                Cell(intent.label),
            ]
            for _, metric, baselines in QUALITY_COLUMNS:
                value = row.get(metric, intent.label)
                beats = bool(baselines) and all(value < row.get(b, intent.label) for b in baselines)
                cells.append(Cell("–" if np.isnan(value) else f"{value:.3f}", bold=beats))
            cells += [
                Cell(f"{_percent(row.tstr.get(c))} / {_percent(row.trtr.get(c))}")
                for c in classifiers
            ]
            cells += [
                Cell(f"{_percent(row.tstr_pure.get(c))} / {_percent(row.tstr_real_pure.get(c))}")
                for c in real
            ]
            body.append(cells)
    return header, body


def quality_section(rows: list[QualityRow], folder: Path, display: Display) -> list[Block]:
    """The ChatEMG rows of the quality table (each beside its baselines) and the figure of
    every generator; the appendix has every generator's rows."""
    if not rows:
        return []
    shown = [r for r in rows if display.primary(r.generator)] or rows
    header, body = quality_grid(shown, display)
    caption = QUALITY_CAPTION + (
        f" Rows of the other generators: [{APPENDIX}]({APPENDIX})."
        if len(shown) < len(rows)
        else ""
    )
    png = save(quality_figure(rows, display), folder / "figures", "quality")
    return [
        Heading("Synthetic data quality"),
        Table(header, body, caption),
        Image(
            png.relative_to(folder), "Energy score per intent, each generator beside the baselines"
        ),
    ]


def quality_appendix(rows: list[QualityRow], display: Display) -> list[Block]:
    """Every generator's quality rows, where the main table shows only ChatEMG's."""
    if not rows or all(display.primary(r.generator) for r in rows):
        return []
    header, body = quality_grid(rows, display)
    return [
        Heading("Synthetic data quality, every generator"),
        Table(header, body, QUALITY_CAPTION),
    ]


QUALITY_CAPTION = (
    "Generator quality on real query windows of each intent, prompted with their first"
    " `prompt_length` steps (the Settings list the value). NLL: teacher-forced"
    " cross-entropy per value (nats) beside two floors fitted on the generator's training"
    " chunks: a 'last value + histogram of one-step changes' predictor and the momentum"
    " floor, the next change given the previous one (bold = below both)."
    " Energy: energy score (Gneiting & Raftery 2007) of `quality_samples` completions per"
    " prompt, generated steps, all channels, values / 999, a proper score that the true"
    " distribution minimises; beside persistence (repeat the last prompt step), random"
    " walks of real one-step changes and the nearest training windows' continuations (bold"
    " = below persistence and the random walk). NRMSE: the paper's number, of one"
    " completion: it carries the variance of the sample and of the real continuation, so"
    " even a perfect sampler scores about sqrt(2) x a point forecast at the conditional"
    " mean and need not beat persistence. Discr.: 5-fold cross-validated accuracy of a"
    " random forest telling the generated steps of synthetic windows from real windows of"
    " the same recordings (per-channel mean absolute value, waveform length, zero"
    " crossings, slope-sign changes and the raw steps; all the run's recordings, equal"
    " numbers from each, each recording's windows in one fold: 0.5 = indistinguishable,"
    " 1 = always told apart; report.json holds its Wilson 95 % interval"
    " as discriminative_ci_low/high), beside D floor (two halves of the real windows:"
    " about 0.5 when the procedure is sound) and the same score for persistence and the"
    " random walk on the same prompts (bold = below both). TSTR / TRTR: mean over subjects"
    " of the query accuracy (%) of each classifier trained on N synthetic windows and on N"
    " real support windows, the same N, on every intent-inferral recording."
    " Augmentations perturb the real continuation: their scores measure how far they"
    " stray from the real data, not forecasts."
)


def quality_figure(rows: list[QualityRow], display: Display) -> Figure:
    """One panel per (dataset, scenario): each generator's energy score per intent beside the
    three baselines (:data:`BASELINES`: hatched, each in its generator's colour)."""
    keys = list(dict.fromkeys((r.dataset, r.scenario, r.variant) for r in rows))
    figure, axes = panels(len(keys))
    hatches = dict(zip(BASELINES, ("//", "..", "xx"), strict=True))  # a baseline's bars
    for ax, (dataset, scenario, variant) in zip(axes, keys, strict=False):
        group = [
            r for r in rows if (r.dataset, r.scenario, r.variant) == (dataset, scenario, variant)
        ]
        series = [(r.generator, r, "energy", None) for r in group]
        series += [(name, group[0], f"energy_{name}", hatch) for name, hatch in hatches.items()]
        width = 0.8 / len(series)
        for j, (name, row, metric, hatch) in enumerate(series):
            xs = [i - 0.4 + width * (j + 0.5) for i in range(len(INTENTS))]
            heights = [row.get(metric, intent.label) for intent in INTENTS]
            label = display.label("generator", name) + (" (baseline)" if hatch else "")
            colour = display.colour("generator", name)
            ax.bar(xs, heights, width, color=colour, hatch=hatch, edgecolor="black", label=label)
        ax.set_xticks(range(len(INTENTS)))
        ax.set_xticklabels([intent.label for intent in INTENTS])
        ax.set_ylabel("energy score of the generated steps")
        ax.set_title(f"{scenario} ({dataset}){variant_lines(variant)}", fontsize=9)
        ax.grid(axis="y", alpha=0.3)
        ax.legend(fontsize=7)
    figure.suptitle(
        "Energy score of completions of real query prompts (lower is better)", fontsize=10
    )
    figure.tight_layout()
    return figure
