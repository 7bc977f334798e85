"""The accuracy tables of a sweep, their sections of a report, their figures and numbers.

One accuracy table per (dataset, scenario, variant, metric) - simulated and real data never
share a table - with rows classifier x method (each synthetic generator its own row; the runs
of one cell that differ only by ``seed`` are its seeds, averaged per recording), columns the
subjects' mean +- std over their recordings (recording level) and the average over subjects.
For every synthetic generator X and every other row of the same classifier the table compares
X with the row with the *subject* as the unit (:func:`chatemg.report.comparisons.compare`),
each pair once (a generator against a later one, ChatEMG first). The table's *primary*
family - ChatEMG (and its intent-conditioned variant) against Self, Self (balanced) and
Fine-tune, every classifier - is Holm-corrected over its members only and gets a verdict
(:func:`chatemg.report.comparisons.primary_family`); every other comparison is *secondary*
(estimate, interval, unadjusted p, a verdict read on those and not a decision). A family that
cannot reject at its number of subjects (:func:`chatemg.stats.can_reject`) runs no test: it
shows its estimates and says why. The paper's own test, the unpaired one-sided rank-sum over
recordings (:func:`chatemg.stats.ranksum_greater`), stays beside it, labelled as the paper's
and never used for a decision. A table is a grid of :class:`~chatemg.report.document.Cell`
so that Markdown, HTML and LaTeX render the same numbers.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from chatemg.report.comparisons import PrimaryFamily
from chatemg.report.display import Display
from chatemg.report.document import (
    APPENDIX,
    Block,
    Cell,
    Heading,
    Image,
    Paragraph,
    Table,
    to_latex,
)
from chatemg.report.formatting import (
    COMPARISON_HEADER,
    comparison_cells,
    json_fields,
    slug,
    variant_text,
)
from chatemg.report.plots import panels, save, variant_lines
from chatemg.report.rows import AccuracyRow, cell_row, compare_rows
from chatemg.report.sweep import Sweep, run_scores
from chatemg.stats import MARGIN

#: Per-recording metrics a table can show: the paper's (every query window), the one on
#: single-intent query windows only, and each one's balanced twin (mean per-intent recall).
METRICS = {
    "accuracy": "all query windows",
    "accuracy_pure": "single-intent query windows",
    "balanced_accuracy": "all query windows, balanced (mean per-intent recall)",
    "balanced_accuracy_pure": "single-intent query windows, balanced (mean per-intent recall)",
}
#: Each metric's balanced twin, shown beside it in its table.
BALANCED = {"accuracy": "balanced_accuracy", "accuracy_pure": "balanced_accuracy_pure"}
#: A metric's part of a table's key and file name.
METRIC_SUFFIX = {
    "accuracy": "", "accuracy_pure": "pure", "balanced_accuracy": "balanced",
    "balanced_accuracy_pure": "balanced-pure",
}  # fmt: skip


@dataclass(frozen=True)
class AccuracyTable:
    dataset: str
    scenario: str
    variant: str  # "" or the sweep's varying overrides, e.g. "scenario.support_seconds=1.3"
    simulated: bool
    subjects: tuple[str, ...]
    synthetic_methods: tuple[str, ...]
    rows: tuple[AccuracyRow, ...]
    metric: str = "accuracy"
    family: PrimaryFamily = PrimaryFamily(0, 0, 1.0, False)
    display: Display = field(default_factory=Display, compare=False, repr=False)

    @property
    def key(self) -> str:
        suffix = METRIC_SUFFIX[self.metric]
        return "-".join(filter(None, [self.scenario, self.dataset, slug(self.variant), suffix]))

    @property
    def title(self) -> str:
        kind = "SIMULATED" if self.simulated else "real"
        variant = f"; {variant_text(self.variant)}" if self.variant else ""
        what = "" if self.metric == "accuracy" else f", {METRICS[self.metric]}"
        return f"{self.scenario} adaptation: {self.dataset} ({kind} data{variant}){what}"

    @property
    def seeded(self) -> bool:
        """Whether a row has several generator seeds (then the table shows both spreads)."""
        return any((row.seeds or 0) > 1 for row in self.rows)

    def best_rows(self) -> set[tuple[str, str]]:
        """(classifier, method) of the best average of each classifier."""
        best = {}
        for row in self.rows:
            if row.classifier not in best or row.average > best[row.classifier].average:
                best[row.classifier] = row
        return {(r.classifier, r.method) for r in best.values()}

    def header(self) -> list[str]:
        subjects = [f"S{i + 1}" for i in range(len(self.subjects))]
        balanced = ["Balanced"] if self.metric in BALANCED else []
        spreads = ["SD seeds"] if self.seeded else []
        return ["Classifier", "Method", *subjects, "Average", *balanced, *spreads]

    def grid(self, percent: bool = True) -> list[list[Cell]]:
        """The table body: each subject's mean (percent), the average over subjects (bold:
        best of its classifier), the balanced twin's average where the runs logged it, and
        the seed-to-seed spread. The per-recording std, the subject-to-subject spread and
        every p-value are in report.json and the comparisons."""
        scale = 100.0 if percent else 1.0
        best = self.best_rows()
        body = []
        for row in self.rows:
            cells = [Cell(self.display.classifier(row.classifier)), Cell(row.method)]
            cells += [
                Cell(f"{row.subject_mean[s] * scale:.1f}" if s in row.subject_mean else "–")
                for s in self.subjects
            ]
            is_best = (row.classifier, row.method) in best
            cells.append(Cell(f"{row.average * scale:.1f}", bold=is_best))
            if self.metric in BALANCED:
                cells.append(Cell(_spread(row.balanced_average, scale)))
            if self.seeded:
                cells.append(Cell(_spread(row.seed_spread, scale)))
            body.append(cells)
        return body

    def legend(self, brief: bool = False) -> str:
        """What the table's columns are, its primary family and its subjects; ``brief``: the
        family and the subjects alone (the columns as an earlier table explained them)."""
        names = ", ".join(f"S{i + 1} = {s}" for i, s in enumerate(self.subjects))
        if brief:
            return f"Columns as in the first table. {self.family.describe()} {names}."
        balanced = (
            f" Balanced = the same rows' average of {BALANCED[self.metric]} (mean per-intent"
            " recall)."
            if self.metric in BALANCED
            else ""
        )
        spreads = (
            " SD seeds = std over seeds of the row's average (rows with one seed: –;"
            " report.json: subject_spread, the std over subjects)."
            if self.seeded
            else ""
        )
        return (
            f"Query {self.metric} (%) on {METRICS[self.metric]} per intent-inferral subject,"
            f" mean over its recordings (report.json: their std); Average = mean over"
            f" subjects, bold = best of each classifier.{balanced}{spreads}"
            f" {self.family.describe()} {names}."
        )

    def comparison_grid(
        self, percent: bool = True, keep: Callable[[AccuracyRow, str], bool] | None = None
    ) -> tuple[list[str], list[list[Cell]]]:
        """The table's comparisons (``keep(baseline row, synthetic label)``: which; default
        all), one row per pair, synthetic minus baseline."""
        scale = 100.0 if percent else 1.0
        body = []
        for row in self.rows:
            for name, c in row.comparisons.items():
                if keep is None or keep(row, name):
                    body.append(comparison_cells(
                        self.display.classifier(row.classifier), name, row.method,
                        c.primary, f"{c.paired.n_subjects} ({c.n_recordings})", c.paired,
                        (c.p_value, c.paired.p_signed_rank_less if c.tested else None),
                        c.p_holm if c.primary else None,
                        c.p_equivalence_holm if c.primary else
                        (c.paired.p_equivalence if c.equivalence_tested else None),
                        c.verdict, scale,
                    ))  # fmt: skip
        return list(COMPARISON_HEADER), body


def _spread(value: float | None, scale: float) -> str:
    return "–" if value is None or np.isnan(value) else f"{value * scale:.1f}"


# ---- from a sweep's runs to its tables ----


def accuracy_tables(sweep: Sweep, margin: float = MARGIN) -> list[AccuracyTable]:
    """One table per (dataset, scenario, variant, metric) of the sweep, in a stable order, its
    equivalence tests at ``margin`` (accuracy units).

    ``accuracy_pure`` and the balanced tables exist where the runs recorded them (older runs
    did not).
    """
    tables = []
    keys = ["dataset", "scenario", "variant"]
    for (dataset, scenario, variant), runs in sweep.runs.groupby(keys, sort=True):
        results = sweep.recordings[sweep.recordings["run_id"].isin(runs["run_id"])]
        for metric in METRICS:
            if metric in results and results[metric].notna().any():
                tables.append(
                    _table(dataset, scenario, variant, runs, results, metric, margin, sweep.display)
                )
    return tables


def _table(
    dataset: str,
    scenario: str,
    variant: str,
    runs: pd.DataFrame,
    results: pd.DataFrame,
    metric: str,
    margin: float,
    display: Display,
) -> AccuracyTable:
    cells = list(zip(runs["method"], runs["generator"], strict=True))
    runs = runs.assign(
        label=[display.row_label(m, g) for m, g in cells],
        order=[
            (display.classifier_rank(c), display.row_order(m, g))
            for c, (m, g) in zip(runs["classifier"], cells, strict=True)
        ],
    ).sort_values("order")
    adds = runs["method"].map(display.adds_windows).astype(bool)
    synthetic = tuple(dict.fromkeys(runs.loc[adds, "label"]))
    scored = run_scores(results, metric)
    twin = BALANCED.get(metric)
    balanced = run_scores(results, twin) if twin in results else {}
    cells = [
        cell
        for _, group in runs.groupby(["classifier", "label"], sort=False)
        if (cell := cell_row(group, scored, balanced, display)) is not None
    ]
    rows, family = compare_rows(cells, synthetic, dataset, margin)
    subjects = tuple(sorted({s for row in rows for s in row.subject_mean}))
    simulated = bool(runs["simulated"].iloc[0])
    return AccuracyTable(
        dataset, scenario, variant, simulated, subjects, synthetic, rows, metric, family, display
    )


# ---- the tables' sections: report.md shows the accuracy ones, the appendix every one ----

#: The metric whose tables and comparisons report.md shows (the others: the appendix).
SHOWN_METRIC = "accuracy"
#: The metrics with a summary figure each.
FIGURE_METRICS = {
    "accuracy": "",
    "accuracy_pure": " (single-intent query windows)",
    "balanced_accuracy": " (balanced accuracy)",
}
#: What report.md shows of each accuracy table: the table with its main comparisons; the
#: table alone (a report over its budget: the comparisons are the appendix's, the headline
#: holds the primary ones); nothing (an ablation, whose design-choices grid holds each point's
#: accuracy). The appendix always holds every table with every comparison.
WITH_COMPARISONS, TABLES_ONLY, APPENDIX_ONLY = "with comparisons", "tables only", "appendix only"


def primary_labels(tables: list[AccuracyTable]) -> set[str]:
    """The labels of the rows whose generators make the primary family (ChatEMG's)."""
    return {row.method for table in tables for row in table.rows if row.primary}


def _shown(table: AccuracyTable) -> Callable[[AccuracyRow, str], bool]:
    """Which comparisons of ``table`` report.md lists: the primary generators against every
    row, and every generator against Self (balanced); the appendix has every pair."""
    primary, control = primary_labels([table]), table.display.control_label
    return lambda row, synthetic: synthetic in primary or row.method == control


def _table_stem(table: AccuracyTable, tables: list[AccuracyTable]) -> str:
    """``<scenario>[-<metric suffix>]`` when one table per scenario and metric, else the
    table's key."""
    shared = sum((t.scenario, t.metric) == (table.scenario, table.metric) for t in tables) > 1
    suffix = METRIC_SUFFIX[table.metric]
    return table.key if shared else "-".join(filter(None, [table.scenario, suffix]))


def accuracy_files(tables: list[AccuracyTable], folder: Path) -> list[Block]:
    """Every table's LaTeX file, and the summary figures (returned as blocks): written once,
    whatever report.md shows of the tables."""
    for table in tables:
        stem = _table_stem(table, tables)
        latex = to_latex(
            table.header(), table.grid(), f"{table.title}. {table.legend()}", f"tab:{stem}"
        )
        (folder / "tables" / f"{stem}.tex").write_text(latex, encoding="utf-8")
    figures: list[Block] = []
    for metric, what in FIGURE_METRICS.items():
        drawn = [t for t in tables if t.metric == metric]
        if drawn:
            png = save(accuracy_figure(drawn), folder / "figures", metric.replace("_", "-"))
            figures.append(
                Image(png.relative_to(folder), f"Query accuracy per scenario and method{what}")
            )
    return figures


def accuracy_section(
    tables: list[AccuracyTable], shown: str, figures: list[Block], display: Display
) -> list[Block]:
    """Each accuracy table as ``shown`` says, then the summary ``figures``."""
    blocks: list[Block] = [Heading("Query accuracy")]
    if shown == APPENDIX_ONLY:
        blocks.append(
            Paragraph(
                f"Each point's accuracy table is in [{APPENDIX}]({APPENDIX}); the design"
                " choices' grid below holds every point's accuracy and its shift."
            )
        )
    if shown == TABLES_ONLY:
        blocks.append(
            Paragraph(
                f"Each table's paired comparisons are in [{APPENDIX}]({APPENDIX}) (this file"
                " would pass its 40 KB budget with them); the headline holds ChatEMG's against"
                f" {display.control_label}."
            )
        )
    if shown != APPENDIX_ONLY:
        # the first table shown explains its columns in full, the later refer to it
        for index, table in enumerate(t for t in tables if t.metric == SHOWN_METRIC):
            blocks += table_blocks(table, _shown(table), index == 0, shown == WITH_COMPARISONS)
    return blocks + figures


def table_blocks(
    table: AccuracyTable, keep=None, first: bool = True, comparisons: bool = True
) -> list[Block]:
    """A table, its legend, and (``comparisons``) those ``keep`` chooses (all by default);
    the captions in full for the ``first`` table of a section, then brief."""
    blocks: list[Block] = [Heading(table.title, 3)]
    blocks.append(Table(table.header(), table.grid(), table.legend(brief=not first)))
    if not comparisons:
        return blocks
    header, body = table.comparison_grid(keep=keep)
    if body:
        caption = COMPARISON_CAPTION if first else COMPARISON_CAPTION_AGAIN
        blocks.append(Table(header, body, caption))
    return blocks


COMPARISON_CAPTION = (
    "Paired comparisons, synthetic minus baseline, the subject the unit (each subject's"
    " paired recordings averaged, a cell's seeds first). Δ HL = Hodges-Lehmann shift"
    " (percentage points) with its exact signed-rank 95 % interval; p > / p < = one-sided"
    " signed-rank p that it helps / hurts (exact, unadjusted); p Holm = two-sided,"
    " Holm-adjusted over the table's primary family (primary rows only); 90 % CI and p"
    " equiv. = the equivalence test at the margin (Holm for a primary row); verdict by"
    " the rules in reports/README.md (a secondary row's is read on unadjusted p-values and is"
    " no decision); – where the family cannot reject at this n."
)
#: The comparisons' caption under every table after the first of a section.
COMPARISON_CAPTION_AGAIN = (
    "Paired comparisons as under the first table: synthetic minus baseline over subjects,"
    " Δ HL with its exact interval, verdict by the rules in reports/README.md."
)


def accuracy_figure(tables: list[AccuracyTable]) -> Figure:
    """One panel per table: bars = average over subjects, error bars = std of subject means."""
    figure, axes = panels(len(tables))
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
            f"{table.scenario} ({table.dataset}, {kind}){variant_lines(table.variant)}", fontsize=9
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


# ---- report.json ----

#: The window protocols a table's runs can follow (``window.single_intent``): every window of
#: the recording labelled by its last step (chatemg's default), or windows cut from maximal
#: single-intent runs only (the authors' released dataset class, ``filter_class``).
PROTOCOLS = {"False": "all_windows", "True": "single_intent_runs"}


def window_protocol(sweep: Sweep, table: AccuracyTable) -> str:
    """The window protocol of a table's runs ("mixed" if they differ, "all_windows" for runs
    from before the setting was logged)."""
    ids = {run_id for row in table.rows for run_id in row.run_ids}
    logged = sweep.runs.loc[sweep.runs["run_id"].isin(ids), "params.window.single_intent"]
    found = {PROTOCOLS.get(str(v), "all_windows") for v in logged}
    return found.pop() if len(found) == 1 else "mixed"


def per_recording(values: pd.Series) -> dict[str, float]:
    """A row's metric per scored recording (mean over its seeds), keyed by the recording's
    pairing keys after the subject (``fold/recording`` where folds were recorded)."""
    return {
        "/".join(str(part) for part in key[1:]) if isinstance(key, tuple) else str(key): float(v)
        for key, v in values.items()
    }


def table_numbers(sweep: Sweep, t: AccuracyTable) -> dict[str, object]:
    """A table's report.json entry: its rows unrounded, each with its recordings and its
    comparisons."""
    return {
        "dataset": t.dataset,
        "scenario": t.scenario,
        "variant": t.variant,
        "simulated": t.simulated,
        "subjects": list(t.subjects),
        "metric": t.metric,
        "protocol": window_protocol(sweep, t),
        "primary_family": vars(t.family),
        "rows": [
            json_fields(
                {
                    "classifier": r.classifier,
                    "method": r.method,
                    "run_id": r.run_id,
                    "run_ids": list(r.run_ids),
                    **({"seeds": r.seeds, "seed_spread": r.seed_spread} if r.seeds else {}),
                    "subject_mean": r.subject_mean,
                    "subject_std": r.subject_std,
                    "average": r.average,
                    "subject_spread": r.subject_spread,
                    "balanced_average": r.balanced_average,
                    "recordings": per_recording(r.accuracies),
                    "comparisons": {k: c.numbers() for k, c in r.comparisons.items()},
                }
            )
            for r in t.rows
        ],
    }
