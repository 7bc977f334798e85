"""Where the open-relax-close motions of a continuous recording lie, from its labels.

The protocol's support set is a recording's first motion, so a continuous capture (the
authors' CSV, the simulator) must be cut into motions. Active runs (open or close) are paired
greedily from the start: a motion is complete once it holds at least one open and one close
run. Consecutive motions are separated at the middle of the relax between them, so each motion
keeps relax on both sides of its movements; the first motion starts at sample 0 and the last
ends at the recording's end (or at the middle of the relax before a trailing, incomplete one).
"""

from __future__ import annotations

from itertools import pairwise

import numpy as np

from chatemg.intents import Intent
from chatemg.recording import Interval

_ACTIVE = (int(Intent.OPEN), int(Intent.CLOSE))


def label_runs(labels: np.ndarray) -> list[tuple[int, int, int]]:
    """Maximal runs of one label as ``(label, start, stop)``."""
    labels = np.asarray(labels)
    if labels.size == 0:
        return []
    cuts = np.flatnonzero(np.diff(labels)) + 1
    starts = np.concatenate([[0], cuts])
    stops = np.concatenate([cuts, [labels.size]])
    return [(int(labels[a]), int(a), int(b)) for a, b in zip(starts, stops, strict=True)]


def find_motions(labels: np.ndarray) -> tuple[Interval, ...]:
    """Sample intervals of the complete motions in ``labels`` (empty if there are none)."""
    groups: list[Interval] = []
    first_start, seen = -1, set()
    leftover_start = -1
    for label, start, stop in label_runs(labels):
        if label not in _ACTIVE:
            continue
        if not seen:
            first_start = start
        seen.add(label)
        leftover_start = first_start
        if seen.issuperset(_ACTIVE):
            groups.append((first_start, stop))
            seen, leftover_start = set(), -1
    if not groups:
        return ()
    edges = [0]
    for (_, previous_stop), (next_start, _) in pairwise(groups):
        edges.append((previous_stop + next_start) // 2)
    last_stop = groups[-1][1]
    edges.append((last_stop + leftover_start) // 2 if leftover_start >= 0 else len(labels))
    return tuple(pairwise(edges))
