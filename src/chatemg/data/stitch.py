"""Lay per-gesture captures out as the paper's open-relax-close motions.

Public Myo datasets store every gesture repetition as its own file, so they hold no
transitions, yet the paper's accuracies include the hard windows that end just after the intent
changed. A *stitched* motion places one cycle's files whole in the paper's order - open, relax
(the whole rest file), close - and lets windows cross the joints inside that motion, never the
gap to another motion. Unstitched, the same layout is kept but each file is a span of its own,
so no window crosses any joint.

Why whole files: a 256-step window holds one intent only if that intent's run is at least 256
samples long. The rest file is 5 s (Myo Armband, 500 samples at 100 Hz) or 3 s (CIIL, ~300);
split in two halves around the open (the earlier layout) neither half held a single-intent
relax window, so every real relax window was mixed while the generators' synthetic ones are
all pure. Whole, the rest segment is as long as the authors' (4-5 s) and holds pure relax
windows; each sample still appears once, and the motion keeps both kinds of transition
(active -> relax, relax -> active). Of a motion's windows about 40 % (Myo) / 46 % (CIIL) end in
relax, closer to the authors' recording (55 % of its samples relax) than the split layout's
~20 %.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from chatemg.intents import Intent
from chatemg.recording import Interval, Recording, Segment

#: The order of one stitched motion; each intent's capture is laid out whole.
MOTION_ORDER: tuple[Intent, ...] = (Intent.OPEN, Intent.RELAX, Intent.CLOSE)


@dataclass(frozen=True)
class Capture:
    """One separately captured file, already converted to the envelope."""

    name: str
    envelope: np.ndarray


@dataclass(frozen=True)
class MotionLayout:
    """Arrays and structure of a recording built from per-gesture captures."""

    envelope: np.ndarray
    labels: np.ndarray
    motions: tuple[Interval, ...]
    segments: tuple[Segment, ...]
    spans: tuple[Interval, ...]

    @staticmethod
    def description(stitched: bool) -> dict[str, object]:
        """Metadata that records how the layout was made."""
        order = " -> ".join(intent.label for intent in MOTION_ORDER)
        return {"stitched": stitched, "motion_order": order}


def lay_out_motions(cycles: Sequence[Mapping[Intent, Capture]], stitch: bool) -> MotionLayout:
    """Concatenate each cycle's relax/open/close captures into one motion (see module doc)."""
    pieces: list[np.ndarray] = []
    labels: list[np.ndarray] = []
    segments: list[Segment] = []
    motions: list[Interval] = []
    spans: list[Interval] = []
    position = 0
    for cycle in cycles:
        motion_start = position
        for intent in MOTION_ORDER:
            capture = cycle[intent]
            piece = capture.envelope
            if piece.shape[0] == 0:
                continue
            segments.append(Segment(position, position + len(piece), capture.name, 0))
            if not stitch:
                spans.append((position, position + len(piece)))
            pieces.append(piece)
            labels.append(np.full(len(piece), int(intent), dtype=np.int8))
            position += len(piece)
        motions.append((motion_start, position))
        if stitch:
            spans.append((motion_start, position))
    return MotionLayout(
        envelope=np.concatenate(pieces).astype(np.int16),
        labels=np.concatenate(labels),
        motions=tuple(motions),
        segments=tuple(segments),
        spans=tuple(spans),
    )


def recording_from_cycles(
    *,
    rec_id: str,
    dataset: str,
    subject: str,
    session: str,
    condition: str,
    cycles: Sequence[Mapping[Intent, Capture]],
    stitch: bool,
    meta: Mapping[str, object],
) -> Recording:
    """A recording whose motions are the given per-gesture cycles, laid out as above."""
    layout = lay_out_motions(cycles, stitch)
    return Recording(
        id=rec_id,
        dataset=dataset,
        subject=subject,
        session=session,
        condition=condition,
        envelope=layout.envelope,
        labels=layout.labels,
        motions=layout.motions,
        segments=layout.segments,
        spans=layout.spans,
        meta={**MotionLayout.description(stitch), "n_cycles": len(cycles), **meta},
    )
