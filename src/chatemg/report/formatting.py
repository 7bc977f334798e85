"""How a report writes its numbers: p-values, shifts with their intervals, a comparison's row
of cells, a sweep's variants, and report.json's fields.

Every table of a report (accuracy, combined, ablation, dose, the design's families) writes a
number the same way through these, so the same comparison reads alike wherever it is shown.
"""

from __future__ import annotations

import re
from typing import Protocol

import numpy as np

from chatemg.report.document import Cell
from chatemg.stats import CONFIDENCE, SIGNIFICANCE, CombinedComparison, PairedComparison
from chatemg.verdict import Verdict

#: The columns of every comparisons table (per table and combined).
COMPARISON_HEADER = (
    "Classifier", "Synthetic", "Baseline", "Family", "Subjects", "Δ HL [95 % CI]",
    "p >", "p <", "p Holm", "90 % CI", "p equiv.", "Verdict",
)  # fmt: skip


def comparison_cells(
    classifier: str,
    synthetic: str,
    baseline: str,
    primary: bool,
    subjects: str,
    c: PairedComparison | CombinedComparison,
    one_sided: tuple[float | None, float | None],
    p_holm: float | None,
    p_equivalence: float | None,
    verdict: Verdict,
    scale: float,
) -> list[Cell]:
    """One row of a comparisons table: the shift with its 95 % interval, the one-sided p both
    ways (unadjusted), the two-sided Holm value (primary only), the 90 % interval and the
    equivalence p (Holm for a primary comparison) that decide equivalence, and the verdict."""
    greater, less = one_sided
    decided = verdict in (Verdict.HELPS, Verdict.HURTS, Verdict.EQUIVALENT) and primary
    return [
        Cell(classifier),
        Cell(synthetic),
        Cell(baseline),
        Cell("primary" if primary else "secondary"),
        Cell(subjects),
        Cell(estimate_text(c, scale)),
        Cell(optional_p(greater)),
        Cell(optional_p(less)),
        Cell(optional_p(p_holm), bold=(p_holm or 1.0) < SIGNIFICANCE),
        Cell(f"[{c.equivalence_low * scale:+.1f}, {c.equivalence_high * scale:+.1f}]"),
        Cell(optional_p(p_equivalence)),
        Cell(str(verdict), bold=decided),
    ]


class Shift(Protocol):
    """What :func:`estimate_text` reads: a shift, its interval and the interval's coverage."""

    estimate: float
    ci_low: float
    ci_high: float
    ci_level: float


def estimate_text(c: Shift, scale: float) -> str:
    """``+5.1 [+1.2, +8.8]``: the shift and its interval, with the interval's exact coverage
    where it falls short of 95 % (``(75 %)``: n <= 5 subjects cannot reach it)."""
    text = f"{c.estimate * scale:+.1f} [{c.ci_low * scale:+.1f}, {c.ci_high * scale:+.1f}]"
    return text if c.ci_level >= CONFIDENCE - 1e-9 else f"{text} ({100 * c.ci_level:.0f} %)"


def optional_p(p: float | None) -> str:
    """A p-value, or "–" where no test was run (or no adjustment applies)."""
    return "–" if p is None else format_p(p)


def format_p(p: float) -> str:
    return f"{p:.2g}" if p >= 1e-3 else f"{p:.1e}"


def json_fields(fields: dict[str, object]) -> dict[str, object]:
    """Numbers for report.json: NaN (an undefined effect size) becomes null, not invalid JSON."""
    return {k: (None if isinstance(v, float) and np.isnan(v) else v) for k, v in fields.items()}


def slug(text: str) -> str:
    """File-name-safe variant: ``scenario.support_seconds=1.3`` -> ``support_seconds-1.3``."""
    text = re.sub(r"[\w.]*\.(?=\w+=)", "", text)  # keep the last part of each key
    return re.sub(r"[^\w.]+", "-", text).strip("-")


def variant_text(variant: str) -> str:
    """A variant ("scenario.query=x, scenario.support_seconds=1.3") as a reader reads it:
    each override without its config group ("query=x, support_seconds=1.3")."""
    overrides = (part.strip().partition("=") for part in variant.split(",") if part.strip())
    return ", ".join(f"{key.split('.')[-1]}={value}" for key, _, value in overrides)


def in_brackets(variant: str) -> str:
    """`` (variant)`` to append to a name (:func:`variant_text`), or nothing for none."""
    return f" ({variant_text(variant)})" if variant else ""
