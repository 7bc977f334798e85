"""The decision rules a report reads a comparison by, stated once (docs/method.md section 8).

A comparison (a synthetic method minus a baseline, the subject the unit) gets one word:

- **helps**: the two-sided signed-rank test rejects after Holm over its family, the shift
  above 0;
- **hurts**: the same test rejects, the shift below 0;
- **equivalent**: the paired equivalence test at the margin rejects after Holm over its
  family (both one-sided tests: the exact 90 % signed-rank interval inside [-m, +m]);
- **inconclusive**: none of these;
- **not testable**: the family cannot reach both a directional verdict and equivalence at
  its number of subjects. The rule is symmetric (docs/method.md section 11): a row where
  "hurts" is out of reach but "equivalent" is not would only ever lean toward "no difference",
  and a tally of such rows reads as evidence of no effect where there is only too few subjects.

*Helps* and *hurts* are one two-sided family rather than two one-sided ones: two families at
5 % each would let a comparison with no effect be called one or the other 10 % of the time.
The price is a floor twice as high (2 / 2**n), so a family over 8 subjects holds at most 6
comparisons. A significant shift smaller than the margin still reads *helps* or *hurts*: its
interval says how small.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable
from enum import StrEnum

from chatemg.stats import SIGNIFICANCE


class Verdict(StrEnum):
    HELPS = "helps"
    HURTS = "hurts"
    EQUIVALENT = "equivalent"
    INCONCLUSIVE = "inconclusive"
    NOT_TESTABLE = "not testable"


def decide(
    p_two_sided: float | None, p_greater: float, p_less: float, p_equivalence: float | None
) -> Verdict:
    """The verdict from a comparison's family-adjusted two-sided and equivalence p-values
    (None where that family cannot reject at its n) and its one-sided p-values (the
    direction); not testable unless both tests can reject."""
    if p_two_sided is None or p_equivalence is None:
        return Verdict.NOT_TESTABLE
    if p_two_sided is not None and p_two_sided < SIGNIFICANCE:
        return Verdict.HELPS if p_greater < p_less else Verdict.HURTS
    if p_equivalence is not None and p_equivalence < SIGNIFICANCE:
        return Verdict.EQUIVALENT
    return Verdict.INCONCLUSIVE


def family_verdict(
    primary: bool,
    tested: tuple[bool, bool],
    adjusted: tuple[float | None, float | None],
    raw: tuple[float, float],
    one_sided: tuple[float, float],
) -> Verdict:
    """A comparison's verdict (:func:`decide`): ``tested`` = whether its (two-sided,
    equivalence) families can reject; it reads the Holm-``adjusted`` (two-sided,
    equivalence) p-values of a primary comparison and the ``raw`` ones of a secondary one
    (then a reading, not a decision)."""
    two_sided, equivalence = adjusted if primary else raw
    return decide(
        two_sided if tested[0] else None,
        *one_sided,
        equivalence if tested[1] else None,
    )


def tally(verdicts: Iterable[str]) -> str:
    """``3 helps, 1 inconclusive``: how many of each word, in :class:`Verdict`'s order."""
    counts = Counter(verdicts)
    order = [str(v) for v in Verdict]
    return ", ".join(f"{counts[v]} {v}" for v in order if counts[v])
