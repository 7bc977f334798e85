"""How many synthetic windows per intent a session makes, read off a decided study.

``chatemg-adapt`` generates its windows while the patient waits, and generating them is most of
the wait (benchmarks/session.md). So the session's default follows the evidence, and only
evidence that was decided: the confirmatory study's primary rows (report.json ``summary``,
docs/method.md section 11), each a count of windows against Self (balanced), which is the count
0. Per classifier the candidates are 0 and every count the study measured; a count is *decided
below the best* where another candidate was shown to beat it - and the only tests the study
holds are each count against 0. So a classifier gets the smallest count whose verdict is
"helps" and 0 when none helps: 0 where ChatEMG hurts (every verdict "hurts" leads there), and
0 where it is equivalent or undecided, since nothing shows the windows are worth their wait.
A classifier's pooled row (over every dataset) speaks for it where the study has one; else its
rows' choices, the largest of them.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from chatemg.report.design import POOLED

#: The sweep dimension that is the dose, as a report's variant names it.
DOSE = "n_synthetic"


@dataclass(frozen=True)
class WindowCountChoice:
    """The counts chosen per classifier and, per classifier, the one line that says why."""

    per_classifier: dict[str, int]
    why: dict[str, str]


def _dose(row: Mapping[str, Any], study_dose: int) -> int:
    """The row's count: its variant's ``n_synthetic`` where a sweep varied it, else the
    study's."""
    for part in str(row.get("variant", "")).split(", "):
        key, _, value = part.partition("=")
        if key == DOSE:
            return int(value)
    return study_dose


def choose_window_count(
    summary: Sequence[Mapping[str, Any]], study_dose: int, report: str
) -> WindowCountChoice:
    """The count per classifier from a decided study's ``summary`` rows (see module doc);
    ``report`` names the study in each line of why. Raises ValueError where no row carries
    a verdict."""
    rows: dict[str, list[Mapping[str, Any]]] = defaultdict(list)
    for row in summary:
        if row.get("verdict") is not None:
            rows[str(row["classifier"])].append(row)
    if not rows:
        raise ValueError("no summary row carries a verdict: the report decided nothing")
    per_classifier, why = {}, {}
    for classifier, mine in sorted(rows.items()):
        pooled = [r for r in mine if r.get("where") == POOLED]
        speaking = pooled or mine
        chosen = [(_choice(r, study_dose), r) for r in speaking]
        count, row = max(chosen, key=lambda c: c[0])
        per_classifier[classifier] = count
        why[classifier] = _why(count, row, report)
    return WindowCountChoice(per_classifier, why)


def _choice(row: Mapping[str, Any], study_dose: int) -> int:
    return _dose(row, study_dose) if row["verdict"] == "helps" else 0


def _why(count: int, row: Mapping[str, Any], report: str) -> str:
    """``0 windows per intent: ChatEMG - Self (balanced) hurts, -4.1 [-6.0, -2.3] points over
    39 subjects (reports/confirm)``."""
    where = "pooled" if row.get("where") == POOLED else row.get("where", "")
    return (
        f"{count} windows per intent: {row.get('contrast', 'ChatEMG - Self (balanced)')}"
        f" {row['verdict']}, {100 * row['estimate']:+.1f} [{100 * row['ci_low']:+.1f},"
        f" {100 * row['ci_high']:+.1f}] points over {row['n_subjects']} subjects"
        f" ({where}, {report})"
    )


def choose_from_report(report: Mapping[str, Any], name: str) -> WindowCountChoice:
    """:func:`choose_window_count` on a loaded report.json (``name``: its folder)."""
    dose = int(report["settings"][DOSE][0])
    return choose_window_count(report["summary"], dose, name)
