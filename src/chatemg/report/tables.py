"""The paper's tables, computed from a sweep: accuracy per subject and method, and NRMSE.

One accuracy table per (dataset, scenario) - simulated and real data never share a table -
with rows classifier x method (each synthetic generator its own row), columns the subjects'
mean +- std over their recordings, the average over subjects, and for every synthetic
generator the one-sided Wilcoxon rank-sum p-value that its per-recording accuracies exceed the
row's (:func:`chatemg.stats.ranksum_greater`, recordings pooled over subjects). A table
is a grid of :class:`Cell` so that Markdown, HTML and LaTeX render the same numbers.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np
import pandas as pd

from chatemg.intents import INTENTS
from chatemg.report.sweep import Sweep
from chatemg.stats import ranksum_greater, summarize_subjects
from chatemg.tracking import QUALITY_METRICS

SIGNIFICANCE = 0.05
CLASSIFIER_ORDER = ("lda", "rf", "transformer")
CLASSIFIER_LABELS = {"lda": "LDA", "rf": "RF", "transformer": "Transformer"}
GENERATOR_LABELS = {  # also the row order of tables and the colour order of figures
    "chatemg": "ChatEMG",
    "variational": "Variational",
    "jitter": "Jitter",
    "magnitude_warp": "Magnitude warp",
    "time_warp": "Time warp",
    "chatemg_paper": "ChatEMG (paper size)",
    "chatemg_tiny": "ChatEMG (tiny)",
}
BASELINE_LABELS = {"self": "Self", "finetune": "Fine-tune"}


def method_label(method: str, generator: str) -> str:
    """``Self``, ``Fine-tune``, or the synthetic method's generator (``ChatEMG``, ...)."""
    if method in BASELINE_LABELS:
        return BASELINE_LABELS[method]
    return GENERATOR_LABELS.get(generator, generator)


@dataclass(frozen=True)
class Cell:
    text: str
    bold: bool = False


@dataclass(frozen=True)
class AccuracyRow:
    """One classifier x method of one scenario, from one MLflow run."""

    classifier: str
    method: str
    synthetic: bool
    run_id: str
    subject_mean: dict[str, float]
    subject_std: dict[str, float]
    average: float
    accuracies: np.ndarray  # per intent-inferral recording, pooled over subjects
    p_values: dict[str, float]  # synthetic method label -> p that it beats this row


@dataclass(frozen=True)
class AccuracyTable:
    dataset: str
    scenario: str
    variant: str  # "" or the sweep's varying overrides, e.g. "scenario.support_seconds=1.3"
    simulated: bool
    subjects: tuple[str, ...]
    synthetic_methods: tuple[str, ...]
    rows: tuple[AccuracyRow, ...]

    @property
    def key(self) -> str:
        return "-".join(filter(None, [self.scenario, self.dataset, slug(self.variant)]))

    @property
    def title(self) -> str:
        kind = "SIMULATED" if self.simulated else "real"
        variant = f"; {self.variant}" if self.variant else ""
        return f"{self.scenario} adaptation: {self.dataset} ({kind} data{variant})"

    def best_rows(self) -> set[tuple[str, str]]:
        """(classifier, method) of the best average of each classifier."""
        best = {}
        for row in self.rows:
            if row.classifier not in best or row.average > best[row.classifier].average:
                best[row.classifier] = row
        return {(r.classifier, r.method) for r in best.values()}

    def header(self) -> list[str]:
        subjects = [f"S{i + 1}" for i in range(len(self.subjects))]
        return ["Classifier", "Method", *subjects, "Average", *self.p_headers()]

    def p_headers(self) -> list[str]:
        return [f"p ({name} >)" for name in self.synthetic_methods]

    def grid(self, percent: bool = True) -> list[list[Cell]]:
        """The table body: accuracy mean +- std (percent), p-values bold below 0.05."""
        scale = 100.0 if percent else 1.0
        best = self.best_rows()
        body = []
        for row in self.rows:
            cells = [Cell(CLASSIFIER_LABELS.get(row.classifier, row.classifier)), Cell(row.method)]
            for subject in self.subjects:
                if subject in row.subject_mean:
                    mean, std = row.subject_mean[subject] * scale, row.subject_std[subject] * scale
                    cells.append(Cell(f"{mean:.1f} ± {std:.1f}"))
                else:
                    cells.append(Cell("–"))
            is_best = (row.classifier, row.method) in best
            cells.append(Cell(f"{row.average * scale:.1f}", bold=is_best))
            for name in self.synthetic_methods:
                p = row.p_values.get(name)
                cells.append(Cell("–") if p is None else Cell(format_p(p), bold=p < SIGNIFICANCE))
            body.append(cells)
        return body

    def legend(self) -> str:
        names = ", ".join(f"S{i + 1} = {s}" for i, s in enumerate(self.subjects))
        return (
            f"Query accuracy (%) per intent-inferral subject, mean ± std over its recordings;"
            f" Average = mean over subjects, bold = best of each classifier. p (X >) ="
            f" one-sided Wilcoxon rank-sum p-value that method X's per-recording accuracies"
            f" exceed the row's (bold < {SIGNIFICANCE}). {names}."
        )


def slug(text: str) -> str:
    """File-name-safe variant: ``scenario.support_seconds=1.3`` -> ``support_seconds-1.3``."""
    text = re.sub(r"[\w.]*\.(?=\w+=)", "", text)  # keep the last part of each key
    return re.sub(r"[^\w.]+", "-", text).strip("-")


def format_p(p: float) -> str:
    return f"{p:.2g}" if p >= 1e-3 else f"{p:.1e}"


def accuracy_tables(sweep: Sweep) -> list[AccuracyTable]:
    """One table per (dataset, scenario, variant) of the sweep, in a stable order."""
    tables = []
    keys = ["dataset", "scenario", "variant"]
    for (dataset, scenario, variant), runs in sweep.runs.groupby(keys, sort=True):
        tables.append(_table(sweep, dataset, scenario, variant, runs))
    return tables


def _table(
    sweep: Sweep, dataset: str, scenario: str, variant: str, runs: pd.DataFrame
) -> AccuracyTable:
    results = sweep.recordings
    runs = runs.assign(
        label=[method_label(m, g) for m, g in zip(runs["method"], runs["generator"], strict=True)],
        order=[_row_order(r) for r in runs.itertuples()],
    ).sort_values("order")
    synthetic = tuple(dict.fromkeys(runs.loc[runs["method"] == "synthetic", "label"]))
    accuracies = {
        run.run_id: results.loc[results["run_id"] == run.run_id, ["subject", "accuracy"]]
        for run in runs.itertuples()
    }
    subjects = tuple(sorted({s for table in accuracies.values() for s in table["subject"]}))
    rows = []
    for run in runs.itertuples():
        summary = summarize_subjects(accuracies[run.run_id])
        pooled = accuracies[run.run_id]["accuracy"].to_numpy(float)
        p_values = {}
        for other in runs.itertuples():
            same_classifier = other.classifier == run.classifier
            if same_classifier and other.label in synthetic and other.label != run.label:
                p_values[other.label] = ranksum_greater(
                    accuracies[other.run_id]["accuracy"].to_numpy(float), pooled
                )
        rows.append(
            AccuracyRow(
                classifier=run.classifier,
                method=run.label,
                synthetic=run.method == "synthetic",
                run_id=run.run_id,
                subject_mean=summary.mean,
                subject_std=summary.std,
                average=summary.average,
                accuracies=pooled,
                p_values=p_values,
            )
        )
    simulated = bool(runs["simulated"].iloc[0])
    return AccuracyTable(dataset, scenario, variant, simulated, subjects, synthetic, tuple(rows))


def _row_order(run) -> tuple[int, int, str]:
    classifier = (
        CLASSIFIER_ORDER.index(run.classifier) if run.classifier in CLASSIFIER_ORDER else 99
    )
    method = {"self": 0, "finetune": 1}.get(run.method, 2)
    generators = list(GENERATOR_LABELS)
    generator = generators.index(run.generator) if run.generator in generators else 99
    return (classifier, method * 100 + generator, run.generator)


@dataclass(frozen=True)
class QualityRow:
    """One generator's quality per intent in one scenario, its baselines beside it.

    ``values[metric][intent]`` for the metrics of
    :data:`chatemg.tracking.QUALITY_METRICS` the run logged;
    ``tstr`` the train-on-synthetic, test-on-real accuracy (None if not logged).
    """

    dataset: str
    scenario: str
    variant: str
    generator: str
    run_id: str
    values: dict[str, dict[str, float]]
    tstr: float | None

    def get(self, metric: str, intent: str) -> float:
        """The value, NaN when the run did not log it."""
        return self.values.get(metric, {}).get(intent, float("nan"))


def quality_rows(sweep: Sweep) -> list[QualityRow]:
    """Per (dataset, scenario, variant, generator): the metrics of its first synthetic run.

    Every classifier of a sweep scores the same cached generator on the same windows, so the
    synthetic runs of one generator carry the same quality; the row names the run it came
    from. (TSTR depends on the classifier; the first run's classifier is the row's.)
    """
    runs = sweep.runs[sweep.runs["method"] == "synthetic"].sort_values("run_name")
    rows = []
    keys = ["dataset", "scenario", "variant", "generator"]
    for (dataset, scenario, variant, generator), group in runs.groupby(keys, sort=True):
        run = group.iloc[0]
        values: dict[str, dict[str, float]] = {}
        for metric in QUALITY_METRICS.values():
            for intent in INTENTS:
                key = f"metrics.{metric}/{intent.label}"
                if key in run and pd.notna(run[key]):
                    values.setdefault(metric, {})[intent.label] = float(run[key])
        tstr = run.get("metrics.tstr")
        if values:
            rows.append(
                QualityRow(
                    dataset, scenario, variant, generator, run["run_id"], values,
                    float(tstr) if tstr is not None and pd.notna(tstr) else None,
                )
            )  # fmt: skip
    return rows


#: (column, metric, baselines it is compared with: bold when below every one of them)
QUALITY_COLUMNS = (
    ("NLL", "nll", ("nll_floor",)),
    ("NLL floor", "nll_floor", ()),
    ("Energy", "energy", ("energy_persistence", "energy_random_walk")),
    ("E persist.", "energy_persistence", ()),
    ("E walk", "energy_random_walk", ()),
    ("E nearest", "energy_nearest", ()),
    ("NRMSE", "nrmse", ()),
    ("NRMSE persist.", "nrmse_persistence", ()),
    ("Discr.", "discriminative", ()),
)


def quality_grid(rows: list[QualityRow]) -> tuple[list[str], list[list[Cell]]]:
    """Header and body of the quality table: one line per (generator, intent)."""
    header = ["Dataset", "Scenario", "Generator", "Intent", *(c[0] for c in QUALITY_COLUMNS)]
    header.append("TSTR")
    body = []
    for row in rows:
        for intent in INTENTS:
            if not any(intent.label in v for v in row.values.values()):
                continue
            cells = [
                Cell(row.dataset),
                Cell(row.scenario),
                Cell(method_label("synthetic", row.generator)),
                Cell(intent.label),
            ]
            for _, metric, baselines in QUALITY_COLUMNS:
                value = row.get(metric, intent.label)
                beats = bool(baselines) and all(value < row.get(b, intent.label) for b in baselines)
                cells.append(Cell("–" if np.isnan(value) else f"{value:.3f}", bold=beats))
            cells.append(Cell("–" if row.tstr is None else f"{100 * row.tstr:.1f}"))
            body.append(cells)
    return header, body
