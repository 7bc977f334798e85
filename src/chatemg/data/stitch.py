"""Lay per-gesture captures out as the paper's open-relax-close motions.

Public Myo datasets store every gesture repetition as its own file, so they hold no
transitions, yet the paper's accuracies include the hard windows that end just after the intent
changed. A *stitched* motion places one cycle's files in the paper's order - relax (first half
of the rest file), open, relax (second half), close - and lets windows cross the joints inside
that motion, never the gap to another motion. Unstitched, the same layout is kept but each piece
is a span of its own, so no window crosses any joint.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from chatemg.intents import Intent
from chatemg.recording import Interval, Recording, Segment

#: The order of one stitched motion: (intent, which part of its capture).
MOTION_ORDER: tuple[tuple[Intent, str], ...] = (
    (Intent.RELAX, "first_half"),
    (Intent.OPEN, "whole"),
    (Intent.RELAX, "second_half"),
    (Intent.CLOSE, "whole"),
)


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
        order = " -> ".join(f"{intent.label}[{part}]" for intent, part in MOTION_ORDER)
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
        for intent, part in MOTION_ORDER:
            capture = cycle[intent]
            half = capture.envelope.shape[0] // 2
            offset, stop = {"first_half": (0, half), "second_half": (half, None)}.get(
                part, (0, None)
            )
            piece = capture.envelope[offset:stop]
            if piece.shape[0] == 0:
                continue
            segments.append(Segment(position, position + len(piece), capture.name, offset))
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
