"""A report's first screen: the question, what was run, the headline table, its sentences and its
figure.

A reader opens report.md to learn whether ChatEMG's windows helped. The headline answers it
once per (dataset, scenario, variant, classifier): Self (balanced) - the control with the
synthetic method's equal windows per intent but no synthetic data - the best other method,
ChatEMG, the difference ChatEMG - Self (balanced) with its interval and its verdict
(:mod:`chatemg.verdict`), on accuracy and on balanced accuracy. The sentences under it are
generated from those rows and the combined comparisons, never typed, so they change when the
numbers do.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import pandas as pd
from matplotlib.figure import Figure

from chatemg import paper
from chatemg.report.ablation import value_order
from chatemg.report.accuracy import BALANCED, AccuracyTable
from chatemg.report.combined import CombinedRow
from chatemg.report.comparisons import Comparison
from chatemg.report.display import Display
from chatemg.report.document import (
    APPENDIX,
    FIRST_SCREEN_WIDTH,
    GLOSSARY,
    Block,
    Cell,
    Heading,
    Image,
    Paragraph,
    Table,
)
from chatemg.report.formatting import estimate_text, in_brackets
from chatemg.report.plots import VERDICT_COLOURS, interval, save
from chatemg.report.rows import AccuracyRow
from chatemg.report.sweep import Sweep
from chatemg.stats import SIGNIFICANCE, CombinedComparison, PairedComparison
from chatemg.tracking import NO_GENERATOR
from chatemg.verdict import tally

#: The paper's settings a run line sets beside the sweep's own (docs/method.md).
PAPER = {
    "n_synthetic": str(paper.N_SYNTHETIC),
    "subjects": str(paper.SUBJECTS),
    "prompt": f"{paper.PROMPT_LENGTH} -> {paper.WINDOW_LENGTH}",
}
QUESTION = (
    "Does synthetic EMG from a generative model, prompted with a few seconds of a new"
    " patient's data, make intent classifiers better than training on that data alone?"
)


@dataclass(frozen=True)
class Difference:
    """ChatEMG - Self (balanced) on one metric: the averages, the shift and the verdict."""

    control: float
    synthetic: float
    estimate: float
    ci_low: float
    ci_high: float
    ci_level: float
    verdict: str

    @classmethod
    def of(cls, control: float, synthetic: float, c: Comparison) -> Difference:
        p = c.paired
        return cls(control, synthetic, p.estimate, p.ci_low, p.ci_high, p.ci_level, str(c.verdict))


@dataclass(frozen=True)
class Finding:
    """One headline row (report.json ``summary``); accuracies and shifts in 0..1."""

    dataset: str
    scenario: str
    variant: str
    simulated: bool
    classifier: str
    synthetic: str  # the generator read (ChatEMG, or its conditioned variant)
    n_subjects: int
    margin: float
    best_other: str  # the best average among the other methods of the classifier
    best_other_average: float
    accuracy: Difference
    balanced: Difference | None  # balanced accuracy, where the runs logged it
    oracle: Difference | None = None  # Oracle (real) - Self (balanced): the headroom
    # whether the table's primary family can reject helps / hurts at its size, and the
    # smallest Holm value it can reach (where it cannot, neither verdict is read: not testable)
    tested: bool = True
    holm_floor: float = 0.0

    def numbers(self) -> dict[str, object]:
        """The report.json entry: the accuracy fields at the top level (as the issue's
        ``verdict``, ``estimate``, ``ci_low``, ``ci_high``, ``margin``), balanced beside."""
        nested = ("accuracy", "balanced", "oracle")
        first = {k: v for k, v in vars(self).items() if k not in nested}
        return (
            first
            | {"self_balanced": self.accuracy.control, self.synthetic: self.accuracy.synthetic}
            | {k: v for k, v in vars(self.accuracy).items() if k not in ("control", "synthetic")}
            | {"balanced_accuracy": vars(self.balanced) if self.balanced else None}
            | ({"oracle": vars(self.oracle)} if self.oracle else {})
        )


def findings(tables: list[AccuracyTable], margin: float) -> list[Finding]:
    """A headline row per classifier of every accuracy table that holds ChatEMG (or its
    conditioned variant) and Self (balanced)."""
    by_key = {(t.dataset, t.scenario, t.variant, t.metric): t for t in tables}
    out = []
    for table in tables:
        if table.metric != "accuracy":
            continue
        twin = by_key.get((table.dataset, table.scenario, table.variant, BALANCED["accuracy"]))
        for classifier in dict.fromkeys(r.classifier for r in table.rows):
            row = _finding(table, twin, classifier, margin)
            if row is not None:
                out.append(row)
    return out


def _finding(
    table: AccuracyTable, twin: AccuracyTable | None, classifier: str, margin: float
) -> Finding | None:
    read = _read(table, classifier)
    if read is None:
        return None
    synthetic, control, comparison = read
    bound = table.display.bound_label  # the oracle: the headroom, never a "best other method"
    mine = [r for r in table.rows if r.classifier == classifier]
    others = [r for r in mine if r.method not in (synthetic.method, control.method, bound)]
    oracle = next((r for r in mine if r.method == bound), None)
    headroom = (
        Difference.of(control.average, oracle.average, control.comparisons[bound])
        if oracle is not None and bound in control.comparisons
        else None
    )
    best = max(others, key=lambda r: r.average, default=None)
    balanced = None
    if twin is not None and (twin_read := _read(twin, classifier)) is not None:
        s, c, comp = twin_read
        balanced = Difference.of(c.average, s.average, comp)
    return Finding(
        table.dataset, table.scenario, table.variant, table.simulated, classifier,
        synthetic.method, comparison.paired.n_subjects, margin,
        best.method if best else "–", best.average if best else float("nan"),
        Difference.of(control.average, synthetic.average, comparison), balanced, headroom,
        table.family.tested, table.family.holm_floor,
    )  # fmt: skip


def _read(
    table: AccuracyTable, classifier: str
) -> tuple[AccuracyRow, AccuracyRow, Comparison] | None:
    """(ChatEMG's row, Self (balanced)'s row, their comparison) of one classifier, or None:
    the first primary row (in table order) compared with the control."""
    rows = [r for r in table.rows if r.classifier == classifier]
    control = next((r for r in rows if r.method == table.display.control_label), None)
    if control is None:
        return None
    for synthetic in rows:
        if synthetic.primary and synthetic.method in control.comparisons:
            return synthetic, control, control.comparisons[synthetic.method]
    return None


def headline_grid(rows: list[Finding], display: Display) -> tuple[list[str], list[list[Cell]]]:
    """The headline table: one line per finding, accuracies in %."""
    header = [
        "Data", "Scenario", "Classifier", "Subjects", display.control_label, "Best other",
        "ChatEMG", f"Δ vs {display.control_short} [95 % CI]", "Verdict",
        "Balanced: Δ [95 % CI]", "Verdict (bal.)",
    ]  # fmt: skip
    with_oracle = any(f.oracle is not None for f in rows)
    if with_oracle:
        header.append(f"{display.bound_label}: Δ [95 % CI]")
    body = []
    for f in rows:
        scenario = f.scenario + in_brackets(f.variant)
        balanced = f.balanced
        body.append(
            [
                Cell(
                    f.dataset
                    if not f.simulated or "simul" in f.dataset
                    else f"{f.dataset} (SIMULATED)"
                ),
                Cell(scenario),
                Cell(display.classifier(f.classifier)),
                Cell(str(f.n_subjects)),
                Cell(f"{100 * f.accuracy.control:.1f}"),
                Cell(f"{f.best_other} {100 * f.best_other_average:.1f}" if others_ran(f) else "–"),
                Cell(f"{100 * f.accuracy.synthetic:.1f}"),
                Cell(estimate_text(f.accuracy, 100.0)),
                Cell(f.accuracy.verdict, bold=True),
                Cell(estimate_text(balanced, 100.0) if balanced else "–"),
                Cell(balanced.verdict if balanced else "–", bold=balanced is not None),
            ]
            + ([Cell(estimate_text(f.oracle, 100.0) if f.oracle else "–")] if with_oracle else [])
        )
    return header, body


def others_ran(finding: Finding) -> bool:
    """Whether the row's table held a method besides ChatEMG, Self (balanced) and the oracle."""
    return not pd.isna(finding.best_other_average)


def sentences(rows: list[Finding], combined: list[CombinedRow], display: Display) -> list[str]:
    """Three to five sentences read off the headline rows and the combined comparisons."""
    control = display.control_label
    if not rows:
        return [
            f"No table holds both ChatEMG and {control}, so there is no headline; the tables"
            " below compare what the sweep ran."
        ]
    margin = rows[0].margin
    out = [
        f"ChatEMG - {control} on accuracy: {tally(f.accuracy.verdict for f in rows)} of"
        f" {len(rows)} rows (margin ±{100 * margin:g} points; two-sided signed-rank test over"
        f" subjects, Holm over each table's primary family, level {SIGNIFICANCE})."
    ]
    parts = []
    for classifier in dict.fromkeys(f.classifier for f in rows):
        mine = [f for f in rows if f.classifier == classifier]
        low = min(100 * f.accuracy.estimate for f in mine)
        high = max(100 * f.accuracy.estimate for f in mine)
        spread = f"{low:+.1f}" if len(mine) == 1 else f"{low:+.1f} to {high:+.1f}"
        text = f"{display.classifier(classifier)} {spread}"
        pooled = _combined(combined, classifier, mine[0].synthetic, mine[0].simulated, control)
        if pooled is not None and pooled.pooled:
            c = pooled.combined
            text += (
                f" (combined over {c.n_subjects} subjects of {c.k} independent tables"
                f" {100 * c.estimate:+.1f} [{100 * c.ci_low:+.1f}, {100 * c.ci_high:+.1f}],"
                f" {pooled.verdict})"
            )
        parts.append(text)
    out.append(f"The shift per classifier, in points: {'; '.join(parts)}.")
    if any(others_ran(f) for f in rows):
        out.append(_others_sentence(rows, control))
    untested = [f for f in rows if not f.tested]
    if untested:
        out.append(
            f"In {len(untested)} of {len(rows)} rows the primary family is too large for its"
            " subjects to reject helps or hurts (smallest attainable Holm value"
            f" {min(f.holm_floor for f in untested):.2g} >= {SIGNIFICANCE}): those rows read"
            " not testable, an interval wholly below or above zero included, and equivalence"
            " is not read either (the rules are symmetric)."
        )
    balanced = [f.balanced.verdict for f in rows if f.balanced is not None]
    if balanced:
        out.append(f"On balanced accuracy (mean per-intent recall): {tally(balanced)}.")
    bounded = [f for f in rows if f.oracle is not None]
    if bounded:
        out.append(headroom_sentence(bounded, display))
    return out


def _others_sentence(rows: list[Finding], control: str) -> str:
    """Whether a method other than ChatEMG and the control has the higher average."""
    beaten = [f for f in rows if f.best_other_average > f.accuracy.synthetic]
    if not beaten:
        return f"ChatEMG has the highest average of the other methods in all {len(rows)} rows."
    names = Counter(f.best_other for f in beaten).most_common()
    listed = ", ".join(f"{name} in {n}" for name, n in names)
    return (
        f"A method other than ChatEMG and {control} has a higher average than ChatEMG in"
        f" {len(beaten)} of {len(rows)} rows ({listed})."
    )


def headroom_sentence(rows: list[Finding], display: Display) -> str:
    """What a perfect generator of the new context adds: Oracle (real) - Self (balanced), and
    in how many rows its interval lies below the margin, where no generator can help."""
    margin = 100 * rows[0].margin
    capped = [f for f in rows if f.oracle is not None and 100 * f.oracle.ci_high < margin]
    shifts = "; ".join(
        f"{display.classifier(f.classifier)} {f.scenario} {estimate_text(f.oracle, 100.0)}"
        for f in rows
        if f.oracle is not None
    )
    verdict = (
        f"in {len(capped)} of {len(rows)} rows its upper bound lies below the ±{margin:g}-point"
        " margin: no generator can help there in this protocol at this window count"
        if capped
        else f"in none of the {len(rows)} rows does its interval lie below the ±{margin:g}-point"
        " margin, so a good enough generator could still help"
    )
    return (
        f"Headroom ({display.bound_label} - {display.control_label}, points): {shifts}; {verdict}."
    )


def _combined(
    rows: list[CombinedRow], classifier: str, synthetic: str, simulated: bool, control: str
) -> CombinedRow | None:
    """The combined ChatEMG - Self (balanced) accuracy row of a classifier (no variant)."""
    return next(
        (
            r
            for r in rows
            if (r.classifier, r.synthetic, r.baseline, r.metric, r.variant, r.simulated)
            == (classifier, synthetic, control, "accuracy", "", simulated)
        ),
        None,
    )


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
            100 * c.estimate, y, xerr=interval(c), fmt="D" if pooled else "o",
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
                100 * balanced.estimate, y + 0.3, xerr=interval(balanced), fmt="s",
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


def opening(sweep: Sweep) -> list[Block]:
    """The first screen's opening lines: the heading, the question, what was run."""
    return [
        Heading("Findings"),
        Paragraph(f"**Question.** {QUESTION}", FIRST_SCREEN_WIDTH),
        Paragraph(run_line(sweep), FIRST_SCREEN_WIDTH),
    ]


def findings_section(
    sweep: Sweep,
    headline: list[Finding],
    combined: list[CombinedRow],
    folder: Path,
    first: list[Block],
) -> list[Block]:
    """The first screen: the question, what was run, the ``first`` findings of a scaling or
    ablation sweep, the headline, its sentences, its figure."""
    display = sweep.display
    control = display.control_label
    blocks: list[Block] = [*opening(sweep), *first]
    if headline:
        header, body = headline_grid(headline, display)
        margin = 100 * headline[0].margin
        caption = (
            f"Accuracy (%) averaged over subjects; Δ = Hodges-Lehmann shift of ChatEMG -"
            f" {control} over subjects (percentage points) with its exact 95 % interval;"
            f" verdict by the rules in [reports/README.md]({GLOSSARY}#verdicts), margin"
            f" ±{margin:g} points. Details, p-values and every other comparison below and in"
            f" [{APPENDIX}]({APPENDIX})."
        )
        blocks.append(Table(header, body, caption, FIRST_SCREEN_WIDTH))
    if headline or not first:
        text = " ".join(sentences(headline, combined, display))
        blocks.append(Paragraph(text, FIRST_SCREEN_WIDTH))
    if headline:
        png = save(headline_figure(headline, combined, display), folder / "figures", "headline")
        blocks.append(Image(png.relative_to(folder), f"ChatEMG - {control} per row, verdicts"))
    blocks.append(Paragraph(f"Every statistic is defined in [reports/README.md]({GLOSSARY})."))
    return blocks


def run_line(sweep: Sweep) -> str:
    """What was run, in one line, each setting beside the paper's where they differ."""
    runs, recordings = sweep.runs, sweep.recordings
    kind = "simulated" if sweep.simulated == {True} else "real"
    scenarios = ", ".join(
        f"{scenario} on {dataset} ({group['subject'].nunique()} subjects)"
        for (scenario, dataset), group in recordings.groupby(["scenario", "dataset"], sort=True)
    )
    parts = [f"{kind} data: {scenarios} (paper: {PAPER['subjects']} held-out subjects)"]
    generated = runs["generator"] != NO_GENERATOR  # the runs of a method that takes one
    n_synthetic = _values(runs, "n_synthetic", generated)
    if n_synthetic:
        parts.append(
            f"{n_synthetic} synthetic windows per intent{_paper(n_synthetic, PAPER['n_synthetic'])}"
        )
        prompt = f"{_values(runs, 'prompt_length')} -> {_values(runs, 'window.length')}"
        parts.append(f"prompts {prompt}{_paper(prompt, PAPER['prompt'])}")
    trained = runs["generator"].map(sweep.display.primary).astype(bool)
    size = _values(runs, "generator.model.name", trained)
    steps = _values(runs, "budget.generator_train.max_steps", trained)
    if size or steps:
        parts.append(
            f"generator {size or 'default'} trained {steps or 'its recipe'} steps (paper:"
            " paper-size model trained to convergence)"
        )
    protocol = _values(runs, "window.single_intent")
    if protocol:
        parts.append(
            {"False": "every window, labelled by its last step",
             "True": "windows cut from single-intent runs (the paper's released code)"}.get(
                protocol, f"window.single_intent {protocol}")
        )  # fmt: skip
    seeds = _values(runs, "seed", generated)
    if seeds:
        parts.append(f"seeds {seeds}")
    commits = run_commits(runs)
    dirty = int(runs["git_sha"].str.endswith(DIRTY).sum())
    parts.append(
        f"commit {commits[0]}"
        if len(commits) == 1
        else f"runs from {len(commits)} commits ({', '.join(commits)}): not one code version"
    )
    if dirty:
        parts.append(f"{dirty} of {len(runs)} runs from a checkout with uncommitted changes")
    return "Run: " + "; ".join(parts) + "."


#: The mark :func:`chatemg.provenance.git_sha` puts on a commit run from a modified checkout.
DIRTY = "-dirty"


def run_commits(runs: pd.DataFrame) -> list[str]:
    """The distinct git commits of the runs (a modified checkout's runs count under their
    commit; the run line says how many were modified)."""
    return sorted({str(sha).removesuffix(DIRTY) for sha in runs["git_sha"]})


def _values(runs: pd.DataFrame, key: str, where: pd.Series | None = None) -> str:
    """The distinct values of a param over the chosen runs, joined ("" if none logged)."""
    column = f"params.{key}"
    if column not in runs:
        return ""
    chosen = runs[column] if where is None else runs.loc[where, column]
    values = sorted({str(v) for v in chosen if v not in ("", None)}, key=value_order)
    return ", ".join(values)


def _paper(ours: str, paper: str) -> str:
    return "" if ours == paper else f" (paper: {paper})"
