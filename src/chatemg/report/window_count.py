"""How many synthetic windows per intent a session needs, read off a measured dose of windows.

``chatemg-adapt`` generates its windows while the patient waits, and generating them is most of
the wait (benchmarks/session.md). The paper's 1000 per intent was never chosen for a CPU, so
the session's default follows a sweep that measured several counts side by side (``n_synthetic``
as a sweep dimension, e.g. ``experiment=paper``, whose report is reports/paper): per classifier
and per combination of the sweep's other settings, the smallest count whose downstream gain -
the Hodges-Lehmann shift of ChatEMG against Self (balanced) that report.json's ``summary`` rows
carry - is within the report's equivalence margin of the largest gain measured. A classifier's
count is the largest of its rows' counts (every setting the sweep measured): none of its rows
loses more than the margin by using it instead of that row's own best count.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

#: The sweep dimension that is the dose, as a report's variant names it.
DOSE = "n_synthetic"


@dataclass(frozen=True)
class WindowCountChoice:
    """The counts chosen and what they were chosen from.

    ``per_row`` maps each (dataset, scenario, other settings, classifier) row, joined with
    `` / ``, to its own smallest count within ``margin`` of its best; ``per_classifier`` holds
    each classifier's largest such count.
    """

    per_classifier: dict[str, int]
    doses: tuple[int, ...]
    margin: float
    per_row: dict[str, int]


def _settings(variant: str) -> dict[str, str]:
    """A report variant (``"n_synthetic=200, window.single_intent=True"``) as its settings."""
    return dict(part.partition("=")[::2] for part in variant.split(", ") if part)


def choose_window_count(summary: Sequence[Mapping[str, Any]], margin: float) -> WindowCountChoice:
    """The count per intent a session can default to, per classifier, from a report's
    ``summary`` rows. Rows without an estimate (too few subjects) are left out. Raises
    ValueError where no row names an ``n_synthetic``: that report measured no dose of windows.
    """
    gains: dict[str, dict[int, float]] = defaultdict(dict)
    classifier_of: dict[str, str] = {}
    for row in summary:
        settings = _settings(str(row.get("variant", "")))
        if DOSE not in settings or row.get("estimate") is None:
            continue
        others = ", ".join(f"{k}={v}" for k, v in sorted(settings.items()) if k != DOSE)
        key = " / ".join((row["dataset"], row["scenario"], others, row["classifier"]))
        gains[key][int(settings[DOSE])] = float(row["estimate"])
        classifier_of[key] = row["classifier"]
    if not gains:
        raise ValueError(f"no summary row names {DOSE}: the report measured no dose of windows")
    per_row = {
        key: min(n for n, gain in by_count.items() if gain >= max(by_count.values()) - margin)
        for key, by_count in sorted(gains.items())
    }
    per_classifier: dict[str, int] = {}
    for key, count in per_row.items():
        classifier = classifier_of[key]
        per_classifier[classifier] = max(count, per_classifier.get(classifier, 0))
    doses = tuple(sorted({n for by_count in gains.values() for n in by_count}))
    return WindowCountChoice(dict(sorted(per_classifier.items())), doses, margin, per_row)


def choose_from_report(report: Mapping[str, Any]) -> WindowCountChoice:
    """:func:`choose_window_count` on a loaded report.json, at the report's own margin."""
    return choose_window_count(report["summary"], float(report["margin"]))
