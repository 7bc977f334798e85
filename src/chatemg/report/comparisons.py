"""A table's paired comparisons: one synthetic row against another row of its classifier,
the subject the unit, and the table's primary family.

The numbers are :mod:`chatemg.stats`' (:func:`~chatemg.stats.pair_by_subject`, then
:func:`~chatemg.stats.paired_comparison`: Hodges-Lehmann shift with its exact signed-rank
interval, d_z, signed-rank p-values both ways and the equivalence test at the report's
margin; Holm over a family where it can reject, :func:`~chatemg.stats.holm_where_testable`)
and the words :mod:`chatemg.verdict`'s (:func:`~chatemg.verdict.family_verdict`); a
:class:`Comparison` only holds them, with what the report needs to show and combine them.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import pandas as pd

from chatemg.report.formatting import format_p, json_fields
from chatemg.stats import (
    SIGNIFICANCE,
    STATS_SEED,
    PairedComparison,
    can_reject,
    holm_where_testable,
    pair_by_subject,
    paired_comparison,
    ranksum_greater,
    smallest_holm,
    smallest_signed_rank_p,
)
from chatemg.verdict import Verdict, family_verdict


@dataclass(frozen=True)
class Comparison:
    """A synthetic method against one row of its table (same classifier), over subjects."""

    paired: PairedComparison
    primary: bool  # a member of the table's primary family
    tested: bool  # its family can reject (two-sided) at its number of subjects
    p_holm: float | None  # two-sided, Holm over the primary family; None: secondary, untested
    p_ranksum: float  # the paper's unpaired rank-sum test over recordings (not a decision)
    n_recordings: int  # the recordings paired before averaging per subject
    differences: np.ndarray  # per subject, synthetic - row
    recordings: frozenset[str]  # "dataset/recording" of the paired recordings
    equivalence_tested: bool = False  # its family can show equivalence at its n
    p_equivalence_holm: float | None = None  # Holm over the primary family, like p_holm

    @property
    def p_value(self) -> float | None:
        """The unadjusted subject-level p-value (> 0) where the comparison is tested."""
        return self.paired.p_signed_rank if self.tested else None

    @property
    def verdict(self) -> Verdict:
        """Its word by :func:`chatemg.verdict.family_verdict`: on the Holm-adjusted p-values
        for a primary comparison, on the unadjusted ones for a secondary one (not a
        decision)."""
        p = self.paired
        adjusted = (self.p_holm, self.p_equivalence_holm)
        return family_verdict(
            self.primary, (self.tested, self.equivalence_tested), adjusted,
            (p.p_two_sided, p.p_equivalence), (p.p_signed_rank, p.p_signed_rank_less),
        )  # fmt: skip

    def numbers(self) -> dict[str, object]:
        """The report.json fields (NaN effect as null; no p-value where no test is run)."""
        tested, equivalence = self.tested, self.equivalence_tested
        paired = self.paired
        return json_fields(
            vars(paired)
            | {
                "p_signed_rank": self.p_value,
                "p_signed_rank_less": paired.p_signed_rank_less if tested else None,
                "p_two_sided": paired.p_two_sided if tested else None,
                "p_equivalence": paired.p_equivalence if equivalence else None,
                "n_recordings": self.n_recordings,
                "primary": self.primary,
                "p_holm": self.p_holm,
                "p_equivalence_holm": self.p_equivalence_holm,
                "verdict": str(self.verdict),
                "p_ranksum": self.p_ranksum,
            }
        )


def compare(
    synthetic: pd.Series, baseline: pd.Series, dataset: str, margin: float
) -> Comparison | None:
    """A synthetic row's per-recording scores against a baseline row's over the subjects both
    were scored on, as a secondary comparison (tested where one test can reject at its n);
    None with no pair."""
    pairs = pair_by_subject(synthetic, baseline)
    if not pairs.subjects:
        return None
    paired = paired_comparison(pairs.synthetic, pairs.baseline, STATS_SEED, margin)
    level = "recording" if "recording" in pairs.recordings.names else "subject"
    names = pairs.recordings.get_level_values(level)
    return Comparison(
        paired=paired,
        primary=False,
        tested=can_reject(paired.n_subjects, sides=2),
        p_holm=None,
        p_ranksum=ranksum_greater(synthetic.to_numpy(float), baseline.to_numpy(float)),
        n_recordings=len(pairs.recordings),
        differences=pairs.synthetic - pairs.baseline,
        recordings=frozenset(f"{dataset}/{name}" for name in names),
        equivalence_tested=can_reject(paired.n_subjects),
    )


@dataclass(frozen=True)
class PrimaryFamily:
    """A table's primary comparisons, as one Holm family, and whether it can reject."""

    members: int
    n_subjects: int  # the most subjects of a member (the floor's most favourable case)
    holm_floor: float  # the smallest two-sided Holm value the family can reach
    tested: bool  # helps / hurts can be decided
    equivalence_floor: float = 1.0  # the smallest Holm value of its equivalence tests
    equivalence_tested: bool = False

    def describe(self) -> str:
        """One line for the table's legend: the family, its floor, and whether it is tested."""
        if not self.members:
            return "No primary comparison (ChatEMG against a baseline) in this table."
        floor = 2 * smallest_signed_rank_p(self.n_subjects)
        text = (
            f"Primary family: {self.members} comparisons (ChatEMG vs Self, Self (balanced),"
            f" Fine-tune) over {self.n_subjects} subjects; smallest attainable two-sided p at"
            f" this n {format_p(floor)}, smallest attainable Holm value"
            f" {format_p(self.holm_floor)} (equivalence: {format_p(self.equivalence_floor)})"
        )
        if self.tested:
            return text + "."
        if self.equivalence_tested:
            return text + (
                f": helps / hurts cannot reject at {SIGNIFICANCE}, so its rows are not testable"
                " (a family that could only say equivalent is not run)."
            )
        return text + f" >= {SIGNIFICANCE}: it cannot reject, so no test is run (estimates only)."


def primary_family(members: list[Comparison]) -> tuple[PrimaryFamily, list[Comparison]]:
    """A table's primary comparisons as one family: the family (its floors at the most
    subjects of a member) and each member Holm-adjusted where the family can reject."""
    n, m = max((c.paired.n_subjects for c in members), default=0), len(members)
    tested = bool(members) and can_reject(n, m, sides=2)
    equivalence = bool(members) and can_reject(n, m)
    family = PrimaryFamily(
        m, n, smallest_holm(n, m, sides=2), tested, smallest_holm(n, m), equivalence
    )
    adjusted = holm_where_testable(
        [c.paired.p_two_sided for c in members], [c.paired.p_equivalence for c in members],
        tested, equivalence,
    )  # fmt: skip
    return family, [
        _in_family(c, tested, equivalence, *p) for c, p in zip(members, adjusted, strict=True)
    ]


def _in_family(
    c: Comparison, tested: bool, equivalence: bool, p_holm: float | None, p_eq: float | None
) -> Comparison:
    """``c`` as a member of its table's primary family, with its Holm-adjusted p-values."""
    return replace(
        c, primary=True, tested=tested, p_holm=p_holm, equivalence_tested=equivalence,
        p_equivalence_holm=p_eq,
    )  # fmt: skip
