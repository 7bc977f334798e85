"""The paper's tables, computed from a sweep: accuracy per subject and method, and NRMSE.

One accuracy table per (dataset, scenario, variant, metric) - simulated and real data never
share a table - with rows classifier x method (each synthetic generator its own row), columns
the subjects' mean +- std over their recordings and the average over subjects. For every
synthetic generator X and every other row of the same classifier the table compares X with the
row *paired* over the recordings both were scored on (:func:`chatemg.stats.paired_comparison`:
mean difference with its bootstrap 95 % interval, standardised effect, one-sided signed-rank
p-value), Holm-corrected over all the table's comparisons; the paper's own test, the unpaired
one-sided rank-sum (:func:`chatemg.stats.ranksum_greater`), stays beside it, labelled as the
paper's. A table is a grid of :class:`Cell` so that Markdown, HTML and LaTeX render the same
numbers.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np
import pandas as pd

from chatemg.intents import INTENTS
from chatemg.report.sweep import Sweep
from chatemg.stats import (
    CombinedComparison,
    PairedComparison,
    combine,
    holm,
    paired_comparison,
    ranksum_greater,
    summarize_subjects,
)
from chatemg.tracking import DISCRIMINATIVE_METRICS, QUALITY_METRICS

SIGNIFICANCE = 0.05
#: Seed of every bootstrap interval and Monte Carlo signed-rank test of a report.
STATS_SEED = 0
#: Per-recording metrics a table can show: the paper's (every query window) and the one on
#: single-intent query windows only.
METRICS = {
    "accuracy": "all query windows",
    "accuracy_pure": "single-intent query windows",
}
CLASSIFIER_ORDER = ("lda", "lda_svd", "rf", "transformer")
CLASSIFIER_LABELS = {
    "lda": "LDA",  # Ledoit-Wolf shrinkage
    "lda_svd": "LDA (SVD)",  # the paper's, unregularised
    "rf": "RF",
    "transformer": "Transformer",
}
GENERATOR_LABELS = {  # also the row order of tables and the colour order of figures
    "chatemg": "ChatEMG",
    "variational": "Variational",
    "jitter": "Jitter",
    "magnitude_warp": "Magnitude warp",
    "time_warp": "Time warp",
    "chatemg_paper": "ChatEMG (paper size)",
    "chatemg_tiny": "ChatEMG (tiny)",
    "persistence": "Persistence",  # the trivial generators (issue 28), the bars to clear
    "random_walk": "Random walk",
    "nearest": "Nearest",
}
BASELINE_LABELS = {  # the methods without a generator, in row order
    "self": "Self",
    "self_balanced": "Self (balanced)",
    "finetune": "Fine-tune",
}


def method_label(method: str, generator: str) -> str:
    """``Self``, ``Self (balanced)``, ``Fine-tune``, or the synthetic method's generator
    (``ChatEMG``, ...)."""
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
    accuracies: pd.Series  # per intent-inferral recording, indexed by pairing_keys
    comparisons: dict[str, Comparison]  # synthetic method label -> it against this row


@dataclass(frozen=True)
class Comparison:
    """A synthetic method against one row of its table (same classifier)."""

    paired: PairedComparison
    p_holm: float  # the paired p-value, Holm-adjusted over the table's comparisons
    p_ranksum: float  # the paper's unpaired rank-sum test
    differences: np.ndarray  # per paired recording, synthetic - row

    def numbers(self) -> dict[str, float | int | None]:
        """The report.json fields (NaN effect as null)."""
        return json_fields(vars(self.paired) | {"p_holm": self.p_holm, "p_ranksum": self.p_ranksum})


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

    @property
    def key(self) -> str:
        pure = "pure" if self.metric == "accuracy_pure" else ""
        return "-".join(filter(None, [self.scenario, self.dataset, slug(self.variant), pure]))

    @property
    def title(self) -> str:
        kind = "SIMULATED" if self.simulated else "real"
        variant = f"; {self.variant}" if self.variant else ""
        what = "" if self.metric == "accuracy" else f", {METRICS[self.metric]}"
        return f"{self.scenario} adaptation: {self.dataset} ({kind} data{variant}){what}"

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
        return [
            header
            for name in self.synthetic_methods
            for header in (f"p Holm ({name} >)", f"p rank-sum, paper ({name} >)")
        ]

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
                comparison = row.comparisons.get(name)
                if comparison is None:
                    cells += [Cell("–"), Cell("–")]
                    continue
                for p in (comparison.p_holm, comparison.p_ranksum):
                    cells.append(Cell(format_p(p), bold=p < SIGNIFICANCE))
            body.append(cells)
        return body

    def legend(self) -> str:
        names = ", ".join(f"S{i + 1} = {s}" for i, s in enumerate(self.subjects))
        return (
            f"Query accuracy (%) on {METRICS[self.metric]} ({self.metric}) per"
            f" intent-inferral subject, mean ± std over its recordings; Average = mean over"
            f" subjects, bold = best of each classifier. p Holm (X >) = one-sided Wilcoxon"
            f" signed-rank p-value that method X beats the row on the same recordings,"
            f" Holm-adjusted over the table's comparisons; p rank-sum, paper (X >) = the"
            f" paper's test, the unpaired one-sided rank-sum over the pooled recordings,"
            f" uncorrected (bold < {SIGNIFICANCE}). {names}."
        )

    def comparison_grid(self, percent: bool = True) -> tuple[list[str], list[list[Cell]]]:
        """Every comparison of the table: effect, interval and the three p-values."""
        scale = 100.0 if percent else 1.0
        header = [
            "Classifier", "Synthetic", "Baseline", "n", "Δ mean [95 % CI]", "Effect (d_z)",
            "p signed-rank", "p Holm", "p rank-sum (paper)",
        ]  # fmt: skip
        body = []
        for row in self.rows:
            for name, c in row.comparisons.items():
                paired = c.paired
                interval = (
                    f"{paired.mean_difference * scale:+.1f}"
                    f" [{paired.ci_low * scale:+.1f}, {paired.ci_high * scale:+.1f}]"
                )
                effect = "–" if np.isnan(paired.effect_size) else f"{paired.effect_size:+.2f}"
                body.append(
                    [
                        Cell(CLASSIFIER_LABELS.get(row.classifier, row.classifier)),
                        Cell(name),
                        Cell(row.method),
                        Cell(str(paired.n)),
                        Cell(interval, bold=paired.ci_low > 0),
                        Cell(effect),
                        Cell(format_p(paired.p_signed_rank)),
                        Cell(format_p(c.p_holm), bold=c.p_holm < SIGNIFICANCE),
                        Cell(format_p(c.p_ranksum)),
                    ]
                )
        return header, body


def json_fields(fields: dict[str, object]) -> dict[str, object]:
    """Numbers for report.json: NaN (an undefined effect size) becomes null, not invalid JSON."""
    return {k: (None if isinstance(v, float) and np.isnan(v) else v) for k, v in fields.items()}


def slug(text: str) -> str:
    """File-name-safe variant: ``scenario.support_seconds=1.3`` -> ``support_seconds-1.3``."""
    text = re.sub(r"[\w.]*\.(?=\w+=)", "", text)  # keep the last part of each key
    return re.sub(r"[^\w.]+", "-", text).strip("-")


def format_p(p: float) -> str:
    return f"{p:.2g}" if p >= 1e-3 else f"{p:.1e}"


def accuracy_tables(sweep: Sweep) -> list[AccuracyTable]:
    """One table per (dataset, scenario, variant, metric) of the sweep, in a stable order.

    ``accuracy_pure`` tables exist where the runs recorded it (older runs did not).
    """
    tables = []
    keys = ["dataset", "scenario", "variant"]
    for (dataset, scenario, variant), runs in sweep.runs.groupby(keys, sort=True):
        for metric in METRICS:
            results = sweep.recordings[sweep.recordings["run_id"].isin(runs["run_id"])]
            if metric in results and results[metric].notna().any():
                tables.append(_table(sweep, dataset, scenario, variant, runs, metric))
    return tables


def pairing_keys(results: pd.DataFrame) -> list[str]:
    """The columns naming one scored recording: its fold (where recorded) and its id."""
    return [c for c in ("fold", "recording") if c in results and results[c].notna().all()]


def _table(
    sweep: Sweep, dataset: str, scenario: str, variant: str, runs: pd.DataFrame, metric: str
) -> AccuracyTable:
    results = sweep.recordings[sweep.recordings["run_id"].isin(runs["run_id"])]
    keys = pairing_keys(results)
    runs = runs.assign(
        label=[method_label(m, g) for m, g in zip(runs["method"], runs["generator"], strict=True)],
        order=[_row_order(r) for r in runs.itertuples()],
    ).sort_values("order")
    synthetic = tuple(dict.fromkeys(runs.loc[runs["method"] == "synthetic", "label"]))
    scored = {}
    for run in runs.itertuples():
        mine = results.loc[results["run_id"] == run.run_id, ["subject", *keys, metric]]
        scored[run.run_id] = mine.dropna(subset=[metric]).rename(columns={metric: "accuracy"})
    subjects = tuple(sorted({s for table in scored.values() for s in table["subject"]}))
    pending = []  # (run, summary, accuracies, {label: (paired, ranksum, differences)})
    for run in runs.itertuples():
        if scored[run.run_id].empty:
            continue
        summary = summarize_subjects(scored[run.run_id][["subject", "accuracy"]])
        accuracies = scored[run.run_id].set_index(keys)["accuracy"]
        found = {}
        for other in runs.itertuples():
            same_classifier = other.classifier == run.classifier
            if same_classifier and other.label in synthetic and other.label != run.label:
                theirs = scored[other.run_id].set_index(keys)["accuracy"]
                both = pd.concat([theirs, accuracies], axis=1, join="inner").to_numpy(float)
                if len(both) == 0:
                    continue
                found[other.label] = (
                    paired_comparison(both[:, 0], both[:, 1], STATS_SEED),
                    ranksum_greater(theirs.to_numpy(float), accuracies.to_numpy(float)),
                    both[:, 0] - both[:, 1],
                )
        pending.append((run, summary, accuracies, found))
    adjusted = iter(
        holm(np.array([c[0].p_signed_rank for *_, found in pending for c in found.values()]))
    )
    rows = []
    for run, summary, accuracies, found in pending:
        comparisons = {
            label: Comparison(paired, float(next(adjusted)), ranksum, differences)
            for label, (paired, ranksum, differences) in found.items()
        }
        rows.append(
            AccuracyRow(
                classifier=run.classifier,
                method=run.label,
                synthetic=run.method == "synthetic",
                run_id=run.run_id,
                subject_mean=summary.mean,
                subject_std=summary.std,
                average=summary.average,
                accuracies=accuracies,
                comparisons=comparisons,
            )
        )
    simulated = bool(runs["simulated"].iloc[0])
    return AccuracyTable(
        dataset, scenario, variant, simulated, subjects, synthetic, tuple(rows), metric
    )


@dataclass(frozen=True)
class CombinedRow:
    """One comparison (classifier, synthetic method, baseline) over a sweep's scenarios and
    datasets: the per-table effects and their Stouffer / stratified-bootstrap combination."""

    simulated: bool
    variant: str
    metric: str
    classifier: str
    synthetic: str
    baseline: str
    per_table: dict[str, PairedComparison]  # "scenario/dataset" -> that table's comparison
    combined: CombinedComparison
    p_holm: float  # Holm over the combined comparisons of one (simulated, variant, metric)

    def numbers(self) -> dict[str, object]:
        return {
            "simulated": self.simulated,
            "variant": self.variant,
            "metric": self.metric,
            "classifier": self.classifier,
            "synthetic": self.synthetic,
            "baseline": self.baseline,
            "per_table": {k: json_fields(vars(v)) for k, v in self.per_table.items()},
            **json_fields(vars(self.combined)),
            "p_holm": self.p_holm,
        }


def combined_comparisons(tables: list[AccuracyTable]) -> list[CombinedRow]:
    """Each comparison combined over the tables of one (simulated, variant, metric).

    Simulated and real tables never combine; neither do variants (a support budget is another
    experiment) nor the two metrics. Holm then corrects over each family's combined p-values.
    """
    groups: dict[tuple, dict[str, Comparison]] = {}
    for table in tables:
        where = f"{table.scenario}/{table.dataset}"
        for row in table.rows:
            for name, comparison in row.comparisons.items():
                key = (table.simulated, table.variant, table.metric, row.classifier, name,
                       row.method)  # fmt: skip
                groups.setdefault(key, {})[where] = comparison
    rows = []
    for key, found in groups.items():
        samples = [c.differences for c in found.values()]
        p_values = [c.paired.p_signed_rank for c in found.values()]
        combined = combine(samples, p_values, STATS_SEED)
        per_table = {where: c.paired for where, c in found.items()}
        rows.append((key, per_table, combined))
    families: dict[tuple, list[int]] = {}
    for index, (key, _, _) in enumerate(rows):
        families.setdefault(key[:3], []).append(index)
    adjusted = np.empty(len(rows))
    for members in families.values():
        adjusted[members] = holm(np.array([rows[i][2].p_stouffer for i in members]))
    return [
        CombinedRow(*key, per_table, combined, float(p))
        for (key, per_table, combined), p in zip(rows, adjusted, strict=True)
    ]


def combined_grid(
    rows: list[CombinedRow], percent: bool = True
) -> tuple[list[str], list[list[Cell]]]:
    """Header and body of the combined-comparison table."""
    scale = 100.0 if percent else 1.0
    header = [
        "Variant", "Metric", "Classifier", "Synthetic", "Baseline", "Tables", "n",
        "Δ mean [95 % CI]", "Effect (d_z)", "p Stouffer", "p Holm",
    ]  # fmt: skip
    body = []
    for row in rows:
        c = row.combined
        effect = "–" if np.isnan(c.effect_size) else f"{c.effect_size:+.2f}"
        body.append(
            [
                Cell(row.variant or "–"),
                Cell(row.metric),
                Cell(CLASSIFIER_LABELS.get(row.classifier, row.classifier)),
                Cell(row.synthetic),
                Cell(row.baseline),
                Cell(str(c.k)),
                Cell(str(c.n)),
                Cell(
                    f"{c.mean_difference * scale:+.1f} [{c.ci_low * scale:+.1f},"
                    f" {c.ci_high * scale:+.1f}]",
                    bold=c.ci_low > 0,
                ),
                Cell(effect),
                Cell(format_p(c.p_stouffer)),
                Cell(format_p(row.p_holm), bold=row.p_holm < SIGNIFICANCE),
            ]
        )
    return header, body


def _classifier_rank(classifier: str) -> int:
    """A classifier's place in tables: :data:`CLASSIFIER_ORDER`, unknown ones last."""
    return CLASSIFIER_ORDER.index(classifier) if classifier in CLASSIFIER_ORDER else 99


def _row_order(run) -> tuple[int, int, str]:
    classifier = _classifier_rank(run.classifier)
    baselines = list(BASELINE_LABELS)
    method = baselines.index(run.method) if run.method in baselines else len(baselines)
    generators = list(GENERATOR_LABELS)
    generator = generators.index(run.generator) if run.generator in generators else 99
    return (classifier, method * 100 + generator, run.generator)


@dataclass(frozen=True)
class QualityRow:
    """One generator's quality per intent in one scenario, its baselines beside it.

    ``values[metric][intent]`` for the metrics of :data:`chatemg.tracking.QUALITY_METRICS`
    and :data:`chatemg.tracking.DISCRIMINATIVE_METRICS` the run logged; ``tstr`` and ``trtr``
    the query accuracy of each classifier trained on N synthetic windows and on N real support
    windows, ``{classifier: accuracy}`` over the generator's runs that logged them.
    """

    dataset: str
    scenario: str
    variant: str
    generator: str
    run_id: str
    values: dict[str, dict[str, float]]
    tstr: dict[str, float]
    trtr: dict[str, float]

    def get(self, metric: str, intent: str) -> float:
        """The value, NaN when the run did not log it."""
        return self.values.get(metric, {}).get(intent, float("nan"))


def quality_rows(sweep: Sweep) -> list[QualityRow]:
    """Per (dataset, scenario, variant, generator): the metrics of its first synthetic run.

    Every classifier of a sweep scores the same cached generator on the same windows, so the
    synthetic runs of one generator carry the same quality; the row names the run it came
    from. TSTR and TRTR depend on the classifier: they come from each classifier's run.
    """
    runs = sweep.runs[sweep.runs["method"] == "synthetic"].sort_values("run_name")
    rows = []
    keys = ["dataset", "scenario", "variant", "generator"]
    for (dataset, scenario, variant, generator), group in runs.groupby(keys, sort=True):
        run = group.iloc[0]
        values: dict[str, dict[str, float]] = {}
        for metric in (*QUALITY_METRICS.values(), *DISCRIMINATIVE_METRICS):
            for intent in INTENTS:
                key = f"metrics.{metric}/{intent.label}"
                if key in run and pd.notna(run[key]):
                    values.setdefault(metric, {})[intent.label] = float(run[key])
        tstr, trtr = (_by_classifier(group, f"metrics.{name}") for name in ("tstr", "trtr"))
        if values:
            rows.append(
                QualityRow(dataset, scenario, variant, generator, run["run_id"], values, tstr, trtr)
            )
    return rows


def _by_classifier(runs: pd.DataFrame, column: str) -> dict[str, float]:
    """``{classifier: value}`` of the runs that logged ``column`` (the first run of each)."""
    if column not in runs:
        return {}
    logged = runs[runs[column].notna()].drop_duplicates("classifier")
    return {str(c): float(v) for c, v in zip(logged["classifier"], logged[column], strict=True)}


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
    (
        "Discr.",
        "discriminative_accuracy",
        ("discriminative_accuracy_persistence", "discriminative_accuracy_random_walk"),
    ),
    ("D floor", "discriminative_floor", ()),
    ("D persist.", "discriminative_accuracy_persistence", ()),
    ("D walk", "discriminative_accuracy_random_walk", ()),
)


def _percent(value: float | None) -> str:
    """An accuracy as a percentage, "–" when there is none."""
    return "–" if value is None else f"{100 * value:.1f}"


def in_brackets(text: str) -> str:
    """`` (text)`` to append to a name, or nothing for empty ``text`` (a sweep's variant)."""
    return f" ({text})" if text else ""


def quality_grid(rows: list[QualityRow]) -> tuple[list[str], list[list[Cell]]]:
    """Header and body of the quality table: one line per (generator, intent); a variant's
    generator is named with its overrides (an ablation sweep's knobs all run "ChatEMG"). The
    last columns are TSTR / TRTR (%), one per classifier of the sweep."""
    header = ["Dataset", "Scenario", "Generator", "Intent", *(c[0] for c in QUALITY_COLUMNS)]
    logged = {c for row in rows for c in (*row.tstr, *row.trtr)}
    classifiers = sorted(logged, key=lambda c: (_classifier_rank(c), c))
    header += [f"TSTR / TRTR {CLASSIFIER_LABELS.get(c, c)}" for c in classifiers]
    body = []
    for row in rows:
        for intent in INTENTS:
            if not any(intent.label in v for v in row.values.values()):
                continue
            cells = [
                Cell(row.dataset),
                Cell(row.scenario),
                Cell(method_label("synthetic", row.generator) + in_brackets(row.variant)),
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
            body.append(cells)
    return header, body
