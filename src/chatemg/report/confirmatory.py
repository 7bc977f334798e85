"""A confirmatory report's first screen and its families' tables (docs/method.md section 11).

Where a sweep's runs name a design (:mod:`chatemg.report.design`), the first screen answers
the design's question and nothing else: the primary family's rows (each with its verdict, the
floors its tests could reach and the shift it could detect), sentences read off those rows,
and a forest figure. The secondary and exploratory families follow in the details. Every word
comes from the rows, so it changes when the numbers do.
"""

from __future__ import annotations

from pathlib import Path

from matplotlib.figure import Figure

from chatemg.report.design import POOLED, DecidedRow, Design, decided
from chatemg.report.display import Display
from chatemg.report.document import (
    FIRST_SCREEN_WIDTH,
    Block,
    Cell,
    Heading,
    Image,
    Paragraph,
    Table,
)
from chatemg.report.formatting import estimate_text, format_p
from chatemg.report.headroom import ShareRow
from chatemg.report.plots import VERDICT_COLOURS, save
from chatemg.stats import SIGNIFICANCE
from chatemg.verdict import tally


def family(rows: list[DecidedRow], name: str) -> list[DecidedRow]:
    return [r for r in rows if r.family == name]


def first_screen(
    design: Design,
    rows: list[DecidedRow],
    shares: list[ShareRow],
    opening: list[Block],
    folder: Path,
    display: Display,
) -> list[Block]:
    """The question, ``opening`` (what was run), the primary table, its sentences (and where
    there is room, how much the generator takes), its figure."""
    primary = family(rows, "primary")
    margin = 100 * _margin_of(primary)
    caption = (
        f"Design `{design.name}` ({design.kind}"
        + (f", registered in commit {design.registered[:7]}" if design.registered else "")
        + "). Δ ="
        " Hodges-Lehmann shift over subjects (points) with its exact 95 % interval; Holm over"
        f" the {len(primary)} rows, level {SIGNIFICANCE}, margin ±{margin:g} points; floors ="
        " the smallest Holm value each test can reach (directional / equivalence); mde₈₀ = the"
        " smallest shift detected with 80 % power (points)."
    )
    blocks = [
        *opening,
        Table(*grid(primary, display), caption, FIRST_SCREEN_WIDTH),
        Paragraph(
            " ".join(sentences(rows, display) + share_sentences(shares, display)),
            FIRST_SCREEN_WIDTH,
        ),
    ]
    if primary:
        png = save(decision_figure(primary, display), folder / "figures", "primary")
        blocks.append(Image(png.relative_to(folder), "The primary family: shifts and verdicts"))
    return blocks


def share_sentences(shares: list[ShareRow], display: Display) -> list[str]:
    """Where there is room (the oracle's headroom above 0) and how much the generator takes."""
    if not shares:
        return []
    first = shares[0]
    roomy = [r for r in shares if r.share is not None]
    parts = [
        f"{display.classifier(r.classifier)} {r.where} {_headroom_text(r)}, {r.generator} takes"
        f" {r.share:.2f} [{r.share_low:.2f}, {r.share_high:.2f}] of it"
        for r in roomy
    ]
    closed = [f"{display.classifier(r.classifier)} {r.where}" for r in shares if r.share is None]
    if closed:
        parts.append(f"no room (its interval reaches 0) for {', '.join(closed)}")
    return [f"Headroom ({first.bound} - {first.control}, points, exploratory): {'; '.join(parts)}."]


def share_grid(shares: list[ShareRow], display: Display) -> tuple[list[str], list[list[Cell]]]:
    header = ["Data", "Classifier", "Subjects", "Headroom [95 % CI]", "Gain", "Share [95 % CI]"]
    body = [
        [
            Cell(r.where),
            Cell(display.classifier(r.classifier)),
            Cell(str(r.n_subjects)),
            Cell(_headroom_text(r)),
            Cell(f"{100 * r.gain:+.1f}"),
            Cell(
                f"{r.share:.2f} [{r.share_low:.2f}, {r.share_high:.2f}]"
                if r.share is not None
                else "– (no room)"
            ),
        ]
        for r in shares
    ]
    return header, body


#: What each family's table caption says of its tests.
FAMILY_TESTS = {
    "secondary": "Holm over its own rows; the symmetric verdict rules",
    "exploratory": "estimates and unadjusted p-values, no verdict",
}


def family_sections(
    rows: list[DecidedRow], shares: list[ShareRow], display: Display, names: tuple[str, ...]
) -> list[Block]:
    """The tables of the families ``names`` (report.md: the secondary one; the appendix: the
    exploratory one, which would pass report.md's size budget), and the headroom shares."""
    blocks: list[Block] = []
    for name in names:
        what = FAMILY_TESTS[name]
        mine = family(rows, name)
        if mine:
            blocks += [
                Heading(f"The {name} family", 3),
                Paragraph(" ".join(_family_sentences(mine, display))),
                Table(*grid(mine, display), f"{name.capitalize()}: {what}."),
            ]
    if shares:
        first = shares[0]
        blocks += [
            Heading("Headroom and the generator's share of it", 3),
            Table(
                *share_grid(shares, display),
                f"Exploratory. Headroom = Hodges-Lehmann shift of {first.bound} -"
                f" {first.control} (points) with its exact 95 % interval; gain = the same for"
                f" {first.generator}; share = the ratio of their mean shifts over subjects, with"
                " a percentile 95 % interval from resampling subjects; no share where the"
                " headroom's interval reaches 0.",
            ),
        ]
    return blocks


def grid(rows: list[DecidedRow], display: Display) -> tuple[list[str], list[list[Cell]]]:
    """A family's rows: where, classifier, subjects, the two averages, the shift, the verdict
    and its power."""
    header = [
        "Contrast", "Data", "Classifier", "Subjects", "Δ [95 % CI]", "Below / above 0",
        "p (Holm)", "Verdict", "Floors", "mde₈₀", "Power",
    ]  # fmt: skip
    body = []
    for r in rows:
        metric = "" if r.metric == "accuracy" else f" ({r.metric})"
        p = r.p_holm if r.p_holm is not None else r.p_two_sided
        body.append(
            [
                Cell(r.contrast + metric),
                Cell(r.where if r.where != POOLED else f"pooled: {' + '.join(r.tables)}"),
                Cell(display.classifier(r.classifier)),
                Cell(str(r.n_subjects)),
                Cell(estimate_text(r, 100.0)),
                Cell(f"{r.subjects_below} / {r.subjects_above}"),
                Cell(format_p(p)),
                Cell(r.verdict or "–", bold=r.verdict is not None),
                Cell(f"{format_p(r.floor_directional)} / {format_p(r.floor_equivalence)}"),
                Cell(_points(r.mde_80)),
                Cell(r.power + (f" by {100 * r.shortfall:.1f}" if r.shortfall else "")),
            ]
        )
    return header, body


def sentences(rows: list[DecidedRow], display: Display) -> list[str]:
    """What the primary family decided, per classifier pooled, where power fell short, and
    what the secondary and exploratory rows say."""
    primary = family(rows, "primary")
    if not primary:
        return ["The sweep holds no table with both rows of the design's primary contrast."]
    contrasts = list(dict.fromkeys(r.contrast for r in primary))
    if len(contrasts) == 1:
        out = [
            f"{contrasts[0]}, primary family: {tally(r.verdict for r in primary)} of"
            f" {len(primary)} rows; {decided(primary)} decided."
        ]
    else:  # each contrast's verdicts apart: one tally over two generators would mix them
        parts = []
        for c in contrasts:
            mine = [r for r in primary if r.contrast == c]
            parts.append(f"{c} {tally(r.verdict for r in mine)} of {len(mine)}")
        out = [
            f"Primary family, {len(primary)} rows, {decided(primary)} decided: {'; '.join(parts)}."
        ]
    pooled = [r for r in primary if r.where == POOLED]
    if pooled:
        out.append(
            "Pooled over the datasets: "
            + "; ".join(
                f"{display.classifier(r.classifier)} {estimate_text(r, 100.0)} over"
                f" {r.n_subjects} subjects ({r.subjects_below} below 0, {r.subjects_above}"
                f" above), {r.verdict}"
                for r in pooled
            )
            + "."
        )
    short = [r for r in primary if r.power == "underpowered"]
    if short:
        out.append(
            f"Underpowered ({len(short)}): "
            + "; ".join(
                f"{r.contrast + ', ' if len(contrasts) > 1 else ''}{_where(r, display)} mde₈₀"
                f" {_points(r.mde_80)} against a shift of {100 * abs(r.estimate):.1f}"
                for r in short
            )
            + "."
        )
    elif all(r.power != "not testable" for r in primary):
        out.append(
            "Every primary row could reach both verdicts (largest floor"
            f" {format_p(max(max(r.floor_directional, r.floor_equivalence) for r in primary))});"
            " no inconclusive row is short of power."
        )
    secondary = family(rows, "secondary")
    if secondary:
        tallies = "; ".join(
            f"{contrast}{_metric_text(group[0].metric)} {tally(r.verdict for r in group)}"
            for contrast, group in _by_contrast(secondary)
        )
        out.append(f"Secondary family ({len(secondary)} rows, details below): {tallies}.")
    return out


def _family_sentences(rows: list[DecidedRow], display: Display) -> list[str]:
    """Each contrast's shifts (the pooled rows where the family has them), in points."""
    return [
        f"{contrast}{_metric_text(group[0].metric)}: "
        + "; ".join(
            f"{_where(r, display)} {estimate_text(r, 100.0)}{' ' + r.verdict if r.verdict else ''}"
            for r in ([r for r in group if r.where == POOLED] or group)
        )
        + "."
        for contrast, group in _by_contrast(rows)
    ]


def _by_contrast(rows: list[DecidedRow]) -> list[tuple[str, list[DecidedRow]]]:
    """Rows grouped by (contrast, metric), in order, each group under its contrast's name."""
    groups: dict[tuple[str, str], list[DecidedRow]] = {}
    for r in rows:
        groups.setdefault((r.contrast, r.metric), []).append(r)
    return [(contrast, group) for (contrast, _), group in groups.items()]


def _metric_text(metric: str) -> str:
    return "" if metric == "accuracy" else f" ({metric})"


def decision_figure(rows: list[DecidedRow], display: Display) -> Figure:
    """The family as a forest plot: each row's shift and 95 % interval coloured by its
    verdict, pooled rows as diamonds, the margin shaded, ±mde₈₀ as grey ticks."""
    figure = Figure(figsize=(7.5, 0.9 + 0.32 * len(rows)))
    ax = figure.add_subplot()
    margin = 100 * _margin_of(rows)
    ax.axvspan(-margin, margin, color="lightgray", alpha=0.5, label=f"margin ±{margin:g}")
    for y, r in enumerate(rows):
        pooled = r.where == POOLED
        ax.errorbar(
            100 * r.estimate, y,
            xerr=[[100 * (r.estimate - r.ci_low)], [100 * (r.ci_high - r.estimate)]],
            fmt="D" if pooled else "o", color=VERDICT_COLOURS.get(r.verdict or "", "gray"),
            capsize=3, markersize=6 if pooled else 4,
        )  # fmt: skip
        if r.mde_80 < float("inf"):
            ax.plot(
                [-100 * r.mde_80, 100 * r.mde_80], [y, y], "|", color="dimgray", markersize=8,
                label="±mde₈₀" if y == 0 else None,
            )  # fmt: skip
    ax.set_yticks(range(len(rows)))
    ax.set_yticklabels([f"{_where(r, display)}: {r.verdict}" for r in rows], fontsize=8)
    ax.set_ylim(len(rows) - 0.4, -0.6)
    ax.axvline(0, color="gray", linewidth=1)
    ax.set_xlabel(f"{rows[0].contrast}: accuracy (points), HL shift, 95 % CI", fontsize=8)
    ax.grid(axis="x", alpha=0.3)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    figure.tight_layout()
    return figure


def _headroom_text(r: ShareRow) -> str:
    return f"{100 * r.headroom:+.1f} [{100 * r.headroom_low:+.1f}, {100 * r.headroom_high:+.1f}]"


def _where(r: DecidedRow, display: Display) -> str:
    return f"{display.classifier(r.classifier)} {'pooled' if r.where == POOLED else r.where}"


def _points(value: float) -> str:
    return f"{100 * value:.1f}" if value < float("inf") else "∞"


def _margin_of(rows: list[DecidedRow]) -> float:
    return rows[0].margin if rows else 0.0
