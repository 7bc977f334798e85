"""How much of the room a generator takes: its share of the oracle's headroom.

The oracle (real held-out windows of the new context, docs/method.md section 6) bounds what
any generator can add at its count: Oracle (real) - Self (balanced) is the *headroom*. A
generator's *share* of it is (generator - control) / (oracle - control), over the same
subjects: 1 where it adds what real windows add, 0 where it adds nothing, below 0 where it
takes away. The ratio of the mean shifts over subjects (a ratio of Hodges-Lehmann shifts would
not be a shift of anything), with a percentile interval from resampling subjects (seeded);
where the headroom's own interval reaches 0 the share is a ratio to nothing, and the row says
so instead of printing it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from chatemg.report.accuracy import AccuracyTable
from chatemg.report.design import table_place
from chatemg.report.rows import AccuracyRow
from chatemg.stats import CONFIDENCE, STATS_SEED, hodges_lehmann, pair_by_subject

#: Subject resamples behind a share's interval.
RESAMPLES = 4000


@dataclass(frozen=True)
class ShareRow:
    """One classifier on one table: the headroom and the generator's share of it."""

    generator: str
    bound: str
    control: str
    classifier: str
    where: str
    n_subjects: int
    headroom: float  # Hodges-Lehmann shift of bound - control, accuracy units
    headroom_low: float
    headroom_high: float
    gain: float  # Hodges-Lehmann shift of generator - control
    share: float | None  # mean(generator - control) / mean(bound - control); None: no room
    share_low: float | None
    share_high: float | None
    room: bool  # the headroom's interval lies above 0


def headroom_shares(
    tables: list[AccuracyTable], generator: str, bound: str, control: str, classifiers: tuple
) -> list[ShareRow]:
    """A row per (table, classifier) of the accuracy tables holding all three rows."""
    out = []
    for table in tables:
        if table.metric != "accuracy":
            continue
        for classifier in classifiers:
            rows = {r.method: r for r in table.rows if r.classifier == classifier}
            if {generator, bound, control} <= set(rows):
                where = table_place(table)
                out.append(_share(rows[generator], rows[bound], rows[control], where))
    return out


def _share(generator: AccuracyRow, bound: AccuracyRow, control: AccuracyRow, where: str):
    gain = pair_by_subject(generator.accuracies, control.accuracies)
    room = pair_by_subject(bound.accuracies, control.accuracies)
    subjects = sorted(set(gain.subjects) & set(room.subjects))
    g = _by_subject(gain, subjects)
    r = _by_subject(room, subjects)
    headroom, low, high, _ = hodges_lehmann(r)
    has_room = low > 0
    share = low_share = high_share = None
    if has_room:
        rng = np.random.default_rng(STATS_SEED)
        draws = rng.integers(0, len(subjects), size=(RESAMPLES, len(subjects)))
        ratios = g[draws].mean(axis=1) / r[draws].mean(axis=1)
        tail = 100 * (1 - CONFIDENCE) / 2
        share = float(g.mean() / r.mean())
        low_share, high_share = (float(v) for v in np.percentile(ratios, [tail, 100 - tail]))
    return ShareRow(
        generator.method, bound.method, control.method, generator.classifier, where,
        len(subjects), headroom, low, high, hodges_lehmann(g)[0], share, low_share,
        high_share, has_room,
    )  # fmt: skip


def _by_subject(pairs, subjects: list[str]) -> np.ndarray:
    """Per-subject differences (first - second) in ``subjects`` order."""
    index = {s: i for i, s in enumerate(pairs.subjects)}
    return np.array([pairs.synthetic[index[s]] - pairs.baseline[index[s]] for s in subjects])
