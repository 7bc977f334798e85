"""A study's families as its design fixed them, each row decided by the symmetric rules.

An exploratory report tests what its tables happen to hold; a confirmatory one tests what was
written down before its run (docs/method.md section 11). The design is a packaged file,
``conf/designs/<name>.yaml``, named by the runs' ``design`` tag (``report.design`` in the
experiment): the classifiers, and the contrasts of each family, ``<row> - <row>`` by the rows'
display labels on one metric. Every contrast is tested on each table of the sweep that holds
both rows (the subject the unit: :func:`chatemg.stats.pair_by_subject`) and, where two tables
or more have disjoint recordings, pooled over them, stratified by table
(:func:`chatemg.stats.combine`). Holm runs over each family's two-sided p-values and,
separately, over its equivalence p-values; a row is testable only where both of its floors lie
below the level (:mod:`chatemg.power`), and carries the smallest shift it detects with 80 %
power. Exploratory rows are estimates with unadjusted p-values and no verdict.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import resources
from typing import Any

import numpy as np
import yaml

from chatemg.power import Floors, floors, mde_80
from chatemg.report.accuracy import AccuracyTable
from chatemg.report.rows import AccuracyRow
from chatemg.report.sweep import ReportError, Sweep
from chatemg.stats import (
    STATS_SEED,
    CombinedComparison,
    PairedComparison,
    combine,
    holm,
    pair_by_subject,
    paired_comparison,
)
from chatemg.verdict import Verdict, decide

#: The runs' tag that names their design.
DESIGN_TAG = "design"
FAMILIES = ("primary", "secondary", "exploratory")
#: Where a pooled row stands in place of a table.
POOLED = "pooled"


@dataclass(frozen=True)
class Contrast:
    """``minuend - subtrahend`` (row labels) on ``metric``."""

    minuend: str
    subtrahend: str
    metric: str = "accuracy"

    @property
    def name(self) -> str:
        return f"{self.minuend} - {self.subtrahend}"


@dataclass(frozen=True)
class Design:
    """A study's classifiers and its families of contrasts (see module doc)."""

    name: str
    classifiers: tuple[str, ...]
    families: dict[str, tuple[Contrast, ...]]
    pooled: frozenset[str]  # the families with a pooled row per contrast and classifier
    registered: str  # the commit that wrote a confirmatory design down before its run ("": none)
    kind: str  # "confirmatory" (written before its run) or "exploratory"
    headroom: tuple[str, str, str] | None = None  # (generator, bound, control) labels


def load_design(name: str) -> Design:
    """``conf/designs/<name>.yaml`` as a :class:`Design`; a :class:`ReportError` naming the
    file where it does not exist or does not say what a design says."""
    path = resources.files("chatemg.conf").joinpath("designs", f"{name}.yaml")
    if not path.is_file():
        raise ReportError(f"design {name!r}: no file conf/designs/{name}.yaml")
    raw = yaml.safe_load(path.read_text(encoding="utf-8")) or {}
    try:
        families = {
            family: tuple(
                Contrast(*entry["contrast"], entry.get("metric", "accuracy"))
                for entry in raw.get(family) or ()
            )
            for family in FAMILIES
        }
        room = raw.get("headroom")
        design = Design(
            name, tuple(raw["classifiers"]), families, frozenset(raw.get("pooled") or ()),
            str(raw.get("registered") or ""), str(raw.get("kind", "exploratory")),
            (room["generator"], room["bound"], room["control"]) if room else None,
        )  # fmt: skip
    except (KeyError, TypeError) as exc:
        raise ReportError(f"conf/designs/{name}.yaml: not a design ({exc})") from None
    if not design.families["primary"]:
        raise ReportError(f"conf/designs/{name}.yaml: no primary contrast")
    return design


def sweep_design(sweep: Sweep) -> Design | None:
    """The design the sweep's runs name (None: an exploratory sweep); a :class:`ReportError`
    where its runs name more than one."""
    if DESIGN_TAG not in sweep.runs:
        return None
    names = {str(v) for v in sweep.runs[DESIGN_TAG] if isinstance(v, str) and v}
    if not names:
        return None
    if len(names) > 1:
        raise ReportError(f"the sweep's runs name {len(names)} designs: {', '.join(sorted(names))}")
    return load_design(names.pop())


@dataclass(frozen=True)
class DecidedRow:
    """One row of a family: a contrast for one classifier on one table, or pooled."""

    family: str
    contrast: str
    metric: str
    classifier: str
    where: str  # "scenario/dataset", or POOLED
    tables: tuple[str, ...]
    n_subjects: int
    minuend: float  # the rows' averages over the paired subjects (None pooled: NaN)
    subtrahend: float
    estimate: float  # Hodges-Lehmann shift, accuracy units
    ci_low: float
    ci_high: float
    ci_level: float
    subjects_above: int  # subjects whose difference is > 0
    subjects_below: int
    p_two_sided: float  # unadjusted
    p_equivalence: float
    p_holm: float | None  # Holm over the family; None: exploratory
    p_equivalence_holm: float | None
    members: int
    floor_directional: float
    floor_equivalence: float
    mde_80: float  # accuracy units; inf: no shift below 10 x the range is detected
    verdict: str | None  # None: exploratory
    power: str  # decided / underpowered / powered but inconclusive / not testable / exploratory
    shortfall: float | None  # underpowered: mde_80 - |estimate|
    margin: float  # of the equivalence test, accuracy units


@dataclass(frozen=True)
class _Tested:
    """A contrast's raw comparison before its family adjusts it."""

    contrast: Contrast
    classifier: str
    where: str
    tables: tuple[str, ...]
    samples: list[np.ndarray]
    averages: tuple[float, float]
    comparison: PairedComparison | CombinedComparison
    one_sided: tuple[float, float]


def decided_rows(tables: list[AccuracyTable], design: Design, margin: float) -> list[DecidedRow]:
    """Every family's rows in the design's order, primary first."""
    out = []
    for family in FAMILIES:
        tested = [
            t
            for contrast in design.families[family]
            for classifier in design.classifiers
            for t in _contrast_rows(tables, contrast, classifier, margin, family in design.pooled)
        ]
        out += _decide_family(family, tested)
    return out


def _contrast_rows(
    tables: list[AccuracyTable], contrast: Contrast, classifier: str, margin: float, pool: bool
) -> list[_Tested]:
    """The contrast on each table that holds both rows, then (``pool``) pooled over the
    disjoint tables."""
    found = []
    for table in tables:
        if table.metric != contrast.metric:
            continue
        pair = _rows(table, classifier, contrast)
        if pair is None:
            continue
        pairs = pair_by_subject(pair[0].accuracies, pair[1].accuracies)
        if not pairs.subjects:
            continue
        paired = paired_comparison(pairs.synthetic, pairs.baseline, STATS_SEED, margin)
        where = table_place(table)
        names = frozenset(f"{table.dataset}/{r}" for r in pairs.recordings.get_level_values(-1))
        averages = (float(pairs.synthetic.mean()), float(pairs.baseline.mean()))
        found.append(
            (
                names,
                _Tested(
                    contrast,
                    classifier,
                    where,
                    (where,),
                    [pairs.synthetic - pairs.baseline],
                    averages,
                    paired,
                    (paired.p_signed_rank, paired.p_signed_rank_less),
                ),
            )
        )
    rows = [t for _, t in found]
    disjoint = [t for i, (names, t) in enumerate(found) if all(
        not names & other for other, _ in found[:i])]  # fmt: skip
    if pool and len(disjoint) > 1:
        samples = [t.samples[0] for t in disjoint]
        pooled = combine(samples, STATS_SEED, margin)
        rows.append(
            _Tested(
                contrast,
                classifier,
                POOLED,
                tuple(t.where for t in disjoint),
                samples,
                (float("nan"), float("nan")),
                pooled,
                (pooled.p_stouffer, pooled.p_stouffer_less),
            )
        )
    return rows


def table_place(table: AccuracyTable) -> str:
    """``scenario/dataset``, with the variant in brackets where the sweep varied a setting
    (a support budget: a table, and rows, of its own; never pooled with another variant,
    whose recordings are the same)."""
    where = f"{table.scenario}/{table.dataset}"
    return f"{where} [{table.variant}]" if table.variant else where


def _rows(
    table: AccuracyTable, classifier: str, contrast: Contrast
) -> tuple[AccuracyRow, AccuracyRow] | None:
    mine = {r.method: r for r in table.rows if r.classifier == classifier}
    if contrast.minuend in mine and contrast.subtrahend in mine:
        return mine[contrast.minuend], mine[contrast.subtrahend]
    return None


def _decide_family(family: str, tested: list[_Tested]) -> list[DecidedRow]:
    """Holm over the family (both tests), floors, power and verdicts."""
    exploratory = family == "exploratory"
    members = 1 if exploratory else len(tested)
    adjusted = holm(np.array([t.comparison.p_two_sided for t in tested]))
    adjusted_equivalence = holm(np.array([t.comparison.p_equivalence for t in tested]))
    rows = []
    for t, p_holm, p_eq_holm in zip(tested, adjusted, adjusted_equivalence, strict=True):
        c = t.comparison
        sizes = [int(s.size) for s in t.samples]
        floor = floors(sizes, members)
        mde = mde_80(t.samples, members, c.estimate, STATS_SEED)
        verdict = None if exploratory else _verdict(floor, float(p_holm), float(p_eq_holm), t)
        power, shortfall = _power(verdict, mde, c.estimate)
        pooled = np.concatenate(t.samples)
        rows.append(
            DecidedRow(
                family,
                t.contrast.name,
                t.contrast.metric,
                t.classifier,
                t.where,
                t.tables,
                int(pooled.size),
                t.averages[0],
                t.averages[1],
                c.estimate,
                c.ci_low,
                c.ci_high,
                c.ci_level,
                int(np.sum(pooled > 0)),
                int(np.sum(pooled < 0)),
                c.p_two_sided,
                c.p_equivalence,
                None if exploratory else float(p_holm),
                None if exploratory else float(p_eq_holm),
                members,
                floor.directional,
                floor.equivalence,
                mde,
                None if verdict is None else str(verdict),
                power,
                shortfall,
                c.margin,
            )
        )
    return rows


def _verdict(floor: Floors, p_holm: float, p_equivalence_holm: float, t: _Tested) -> Verdict:
    """The symmetric rule: not testable unless both verdicts are reachable."""
    if not floor.testable:
        return Verdict.NOT_TESTABLE
    return decide(p_holm, *t.one_sided, p_equivalence_holm)


def _power(verdict: Verdict | None, mde: float, estimate: float) -> tuple[str, float | None]:
    """Whether the row decided, and where it did not, whether it could have."""
    if verdict is None:
        return "exploratory", None
    if verdict is Verdict.NOT_TESTABLE:
        return "not testable", None
    if verdict is not Verdict.INCONCLUSIVE:
        return "decided", None
    if mde > abs(estimate):
        return "underpowered", mde - abs(estimate)
    return "powered but inconclusive", None


def row_numbers(row: DecidedRow) -> dict[str, Any]:
    """The report.json entry (inf and NaN as null)."""
    out: dict[str, Any] = {}
    for key, value in vars(row).items():
        if isinstance(value, float) and not np.isfinite(value):
            value = None
        out[key] = list(value) if isinstance(value, tuple) else value
    return out


def decided(rows: list[DecidedRow]) -> int:
    """How many rows a family decided (helps, hurts or equivalent)."""
    return sum(r.power == "decided" for r in rows)
