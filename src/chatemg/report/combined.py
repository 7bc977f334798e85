"""Each comparison combined over a sweep's tables: the rows, their section and forest plot.

A comparison (classifier, synthetic method, baseline) that several tables of one variant and
metric make is combined over the tables whose recordings are disjoint
(:func:`independent_tables`): :func:`chatemg.stats.combine` pools their per-subject
differences (Stouffer's weighted Z of the tables' mid-p values, the shift over all their
subjects); Holm then corrects each family's primary combinations, where that family can
reject (:func:`chatemg.stats.holm_where_testable`), and :func:`chatemg.verdict.family_verdict`
reads each row's word.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

from matplotlib.figure import Figure

from chatemg.report.accuracy import AccuracyTable
from chatemg.report.comparisons import Comparison
from chatemg.report.display import Display
from chatemg.report.document import Block, Cell, Heading, Image, Paragraph, Table
from chatemg.report.formatting import COMPARISON_HEADER, comparison_cells, json_fields
from chatemg.report.plots import interval, panel_legend, panels, save, variant_lines
from chatemg.stats import (
    MARGIN,
    STATS_SEED,
    CombinedComparison,
    PairedComparison,
    can_reject,
    combine,
    combined_can_reject,
    holm_where_testable,
)
from chatemg.verdict import Verdict, family_verdict


@dataclass(frozen=True)
class CombinedRow:
    """One comparison (classifier, synthetic method, baseline) over a sweep's tables whose
    recordings are disjoint: the per-table effects and their combination, the tables it
    combined and the ones it left out (each with its reason)."""

    simulated: bool
    variant: str
    metric: str
    classifier: str
    synthetic: str
    baseline: str
    primary: bool
    per_table: dict[str, PairedComparison]  # "scenario/dataset" -> that table's comparison
    not_combined: dict[str, str]  # "scenario/dataset" -> why it is not in the combination
    combined: CombinedComparison
    tested: bool
    p_holm: float | None  # two-sided, Holm over the primary combined comparisons of one family
    equivalence_tested: bool = False
    p_equivalence_holm: float | None = None  # like p_holm

    @property
    def pooled(self) -> bool:
        """Whether it combines two tables or more (one table's combination is that table's
        own comparison again)."""
        return self.combined.k > 1

    @property
    def tables(self) -> list[str]:
        return list(self.per_table)

    @property
    def verdict(self) -> Verdict:
        """As :attr:`Comparison.verdict`: adjusted for a primary row, unadjusted otherwise."""
        c = self.combined
        adjusted = (self.p_holm, self.p_equivalence_holm)
        return family_verdict(
            self.primary, (self.tested, self.equivalence_tested), adjusted,
            (c.p_two_sided, c.p_equivalence), (c.p_stouffer, c.p_stouffer_less),
        )  # fmt: skip

    def numbers(self) -> dict[str, object]:
        return {
            "simulated": self.simulated,
            "variant": self.variant,
            "metric": self.metric,
            "classifier": self.classifier,
            "synthetic": self.synthetic,
            "baseline": self.baseline,
            "primary": self.primary,
            "tables": self.tables,
            "not_combined": self.not_combined,
            "per_table": {k: _table_entry(v) for k, v in self.per_table.items()},
            **json_fields(vars(self.combined)),
            "p_stouffer": self.combined.p_stouffer if self.tested else None,
            "p_stouffer_less": self.combined.p_stouffer_less if self.tested else None,
            "p_two_sided": self.combined.p_two_sided if self.tested else None,
            "p_holm": self.p_holm,
            "p_equivalence": self.combined.p_equivalence if self.equivalence_tested else None,
            "p_equivalence_holm": self.p_equivalence_holm,
            "verdict": str(self.verdict),
        }


#: What a combined entry repeats of each table's comparison (the tables hold the rest).
PER_TABLE_FIELDS = (
    "n_subjects", "estimate", "ci_low", "ci_high", "ci_level", "mean_difference",
    "effect_size", "p_signed_rank", "p_signed_rank_less", "p_floor",
)  # fmt: skip


def _table_entry(c: PairedComparison) -> dict[str, object]:
    return json_fields({k: getattr(c, k) for k in PER_TABLE_FIELDS})


def independent_tables(found: dict[str, Comparison]) -> tuple[list[str], dict[str, str]]:
    """The tables (in order) whose paired recordings share none with an earlier kept one, and
    why each other one is left out. Shared recordings are found from the recording ids the
    comparisons paired, never from scenario names (the Myo condition and subject scenarios
    score the same intent-inferral recordings)."""
    kept: list[str] = []
    left_out = {}
    for where, comparison in found.items():
        shared = [w for w in kept if found[w].recordings & comparison.recordings]
        if shared:
            n = len(found[shared[0]].recordings & comparison.recordings)
            left_out[where] = f"shares {n} recordings with {shared[0]}"
        else:
            kept.append(where)
    return kept, left_out


def combined_comparisons(tables: list[AccuracyTable], margin: float = MARGIN) -> list[CombinedRow]:
    """Each comparison combined over the independent tables of one (simulated, variant,
    metric), its equivalence test at ``margin``.

    Simulated and real tables never combine; neither do variants (a support budget is another
    experiment) nor the metrics; nor tables that share recordings (:func:`independent_tables`).
    Holm then corrects each family's primary combined comparisons, two-sided and for
    equivalence, where that family can reject; the others are secondary.
    """
    groups: dict[tuple, dict[str, Comparison]] = {}
    for table in tables:
        where = f"{table.scenario}/{table.dataset}"
        for row in table.rows:
            for name, comparison in row.comparisons.items():
                key = (table.simulated, table.variant, table.metric, row.classifier, name,
                       row.method)  # fmt: skip
                groups.setdefault(key, {})[where] = comparison
    pending = []
    for key, found in groups.items():
        kept, left_out = independent_tables(found)
        combined = combine([found[w].differences for w in kept], STATS_SEED, margin)
        primary = all(found[w].primary for w in kept)
        pending.append((key, primary, {w: found[w].paired for w in kept}, left_out, combined))
    families: dict[tuple, list[int]] = {}
    for index, (key, primary, *_) in enumerate(pending):
        if primary:
            families.setdefault(key[:3], []).append(index)
    tested = [combined_can_reject([p[-1].p_floor]) for p in pending]
    equivalence = [can_reject(p[-1].n_subjects) for p in pending]
    adjusted: dict[int, tuple[float | None, float | None]] = {}
    for members in families.values():
        can = combined_can_reject([pending[i][-1].p_floor for i in members], len(members))
        can_equivalence = can_reject(min(pending[i][-1].n_subjects for i in members), len(members))
        p_two_sided = [pending[i][-1].p_two_sided for i in members]
        p_equivalence = [pending[i][-1].p_equivalence for i in members]
        found = holm_where_testable(p_two_sided, p_equivalence, can, can_equivalence)
        for i, p in zip(members, found, strict=True):
            tested[i], equivalence[i], adjusted[i] = can, can_equivalence, p
    rows = []
    for i, (key, primary, per_table, left_out, combined) in enumerate(pending):
        p_holm, p_equivalence_holm = adjusted.get(i, (None, None))
        row = CombinedRow(*key, primary, per_table, left_out, combined, tested[i], p_holm)
        rows.append(
            replace(row, equivalence_tested=equivalence[i], p_equivalence_holm=p_equivalence_holm)
        )
    return rows


def combined_grid(
    rows: list[CombinedRow], display: Display, percent: bool = True
) -> tuple[list[str], list[list[Cell]]]:
    """Header and body of the combined-comparison table (the comparisons' columns, the tables
    combined and the metric in front)."""
    scale = 100.0 if percent else 1.0
    body = []
    for row in rows:
        c = row.combined
        cells = comparison_cells(
            display.classifier(row.classifier), row.synthetic, row.baseline,
            row.primary, f"{c.n_subjects} ({c.k} tables)", c,
            (c.p_stouffer, c.p_stouffer_less) if row.tested else (None, None),
            row.p_holm if row.primary else None,
            row.p_equivalence_holm if row.primary else
            (c.p_equivalence if row.equivalence_tested else None),
            row.verdict, scale,
        )  # fmt: skip
        body.append([Cell(row.metric), *cells])
    return ["Metric", *COMPARISON_HEADER], body


def combined_section(
    rows: list[CombinedRow], folder: Path, display: Display, primary: set[str]
) -> list[Block]:
    """The main combined comparisons (accuracy and balanced accuracy) that pool two tables or
    more (one table's are its own comparisons, above) and the forest plot; ``primary`` the
    labels of the primary family's generators."""
    main = [
        r
        for r in rows
        if r.metric in ("accuracy", "balanced_accuracy")
        and (r.synthetic in primary or r.baseline == display.control_label)
    ]
    if not main:
        return []
    blocks: list[Block] = [Heading("Comparisons combined over scenarios and datasets")]
    shown = [r for r in main if r.pooled]
    if shown:
        header, body = combined_grid(shown, display)
        blocks.append(Table(header, body, COMBINED_CAPTION))
    else:
        blocks.append(Paragraph(NOTHING_COMBINED))
    blocks.append(Paragraph(combination_note(rows)))
    for metric in dict.fromkeys(r.metric for r in shown):  # a forest draws a combination
        stem = "forest" if metric == "accuracy" else f"forest-{metric.replace('_', '-')}"
        figure = forest_figure([r for r in rows if r.metric == metric], display)
        png = save(figure, folder / "figures", stem)
        blocks.append(Image(png.relative_to(folder), f"Forest plot of the comparisons ({metric})"))
    return blocks


def combined_pointer(section: list[Block]) -> list[Block]:
    """:func:`combined_section` for a report over its size budget: its heading and forest
    plots kept, its table and notes left to the appendix (which holds every combined row)."""
    if not section:
        return []
    figures = [block for block in section if isinstance(block, Image)]
    return [section[0], Paragraph(COMBINED_IN_APPENDIX), *figures]


COMBINED_IN_APPENDIX = (
    "This report is over its size budget: the combined comparisons' table is in"
    " [appendix.md](appendix.md) (every combined comparison), the forest plots below."
)
NOTHING_COMBINED = (
    "No two tables of one variant and metric have disjoint recordings, so no comparison is"
    " pooled and no forest plot is drawn: each table's comparisons above are the findings, and"
    " figures/headline.png draws ChatEMG's. The appendix lists every pair and metric."
)
COMBINED_CAPTION = (
    "Each comparison over the tables (scenarios, datasets) of one variant and metric whose"
    " recordings are disjoint: Δ HL over all their subjects with its exact 95 % interval;"
    " p > / p < = Stouffer's weighted Z (weights sqrt(subjects)) of the tables' one-sided"
    " signed-rank mid-p values, each way; p Holm = two-sided, Holm over the primary"
    " comparisons of one variant and metric; 90 % CI and p equiv. = the equivalence test at"
    " the margin over all the subjects; – where no test can reject. The appendix lists every"
    " pair and metric."
)


def combined_appendix(rows: list[CombinedRow], display: Display) -> list[Block]:
    """The appendix's every combined comparison (one table's are its own, shown with it)."""
    pooled = [row for row in rows if row.pooled]
    if not pooled:
        return []
    header, body = combined_grid(pooled, display)
    return [Heading("Every combined comparison"), Table(header, body, COMBINED_CAPTION)]


def combination_note(rows: list[CombinedRow]) -> str:
    """Which tables were combined, and why any other was not (from the rows themselves)."""
    combined = sorted({t for row in rows for t in row.tables})
    left_out = {where: why for row in rows for where, why in row.not_combined.items()}
    text = f"Combined: {', '.join(combined)}."
    if left_out:
        reasons = "; ".join(f"{where} ({why})" for where, why in sorted(left_out.items()))
        text += (
            f" Not combined: {reasons}. Stouffer's method assumes independent evidence, and a"
            " recording counted in two tables would count twice; the first table holding a"
            " recording keeps it."
        )
    return text


def forest_figure(rows: list[CombinedRow], display: Display) -> Figure:
    """The paired comparisons as a forest plot (MOABB's meta-analysis plot, per comparison).

    One panel per (variant, synthetic method), one line per (classifier, baseline): the
    Hodges-Lehmann shift in accuracy over subjects (synthetic - baseline, percentage points)
    and its exact signed-rank interval in each table (one marker per scenario/dataset) and
    combined over the tables with disjoint recordings (black diamond; the line's label
    carries its p-value: Holm-adjusted for a primary comparison).
    """
    keys = list(dict.fromkeys((r.simulated, r.variant, r.synthetic) for r in rows))
    places = list(dict.fromkeys(where for r in rows for where in r.per_table))
    markers = "osv^<>Dph*"
    step = 1 / (len(places) + 2)  # a line's height, shared by its tables and the combination
    figure, axes = panels(len(keys), per_row=2)
    for ax, (simulated, variant, synthetic) in zip(axes, keys, strict=True):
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
                        100 * c.estimate, y + (j + 1) * step, xerr=interval(c),
                        fmt=markers[j % len(markers)], color=f"C{j % 10}", capsize=2,
                        markersize=4, label=where,
                    )  # fmt: skip
            c = row.combined
            ax.errorbar(
                100 * c.estimate, y + (len(places) + 1) * step, xerr=interval(c),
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
        ax.set_title(f"{synthetic} ({kind} data){variant_lines(variant)}", fontsize=9)
        ax.grid(axis="x", alpha=0.3)
    panel_legend(figure, axes, fontsize=8)
    figure.suptitle(
        "Paired comparisons over subjects per scenario/dataset and combined over disjoint"
        " recordings (Stouffer, weights sqrt(subjects))",
        fontsize=10,
    )
    figure.tight_layout(rect=(0, 0.6 / figure.get_figheight(), 1, 1))
    return figure


def _p_label(row: CombinedRow) -> str:
    """``hurts, p Holm 0.01`` (primary), ``p 0.03`` (secondary, two-sided) or ``no test``."""
    if not row.tested:
        return "no test"
    if row.p_holm is not None:
        return f"{row.verdict}, p Holm {row.p_holm:.2g}"
    return f"p {row.combined.p_two_sided:.2g}"
