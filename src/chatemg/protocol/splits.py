"""The adaptation protocol's split of one recording: support = first motion, query = the rest.

This is the paper's few-shot setting: a classifier (or a generator's prompt) may see only the
first open-relax-close motion of a new recording and is scored on the motions after it. A
*support budget* (``support_seconds``) keeps only the first N seconds of each intent's samples
in that motion, to study how little data suffices; windows then lie inside one intent's piece.
"""

from __future__ import annotations

from dataclasses import dataclass

from chatemg.data.motions import label_runs
from chatemg.errors import WindowError
from chatemg.intents import INTENTS, Intent
from chatemg.protocol.windows import Windows, WindowSpec, allowed_intervals, extract_windows
from chatemg.recording import SAMPLE_RATE_HZ, Interval, Recording


@dataclass(frozen=True)
class SupportQuery:
    """Windows of one recording's support set and of its query set."""

    recording_id: str
    support: Windows
    query: Windows


def support_regions(
    recording: Recording, support_seconds: float | None = None
) -> tuple[Interval, ...]:
    """Samples of the first motion, or its first ``support_seconds`` of each intent.

    An intent's samples in the motion may come in pieces (an authors' motion has relax on both
    sides of its movements); the budget runs through them in time order.
    """
    if support_seconds is None:
        return (recording.motions[0],)
    if support_seconds <= 0:
        raise WindowError(f"support_seconds must be > 0, got {support_seconds}")
    budget = round(support_seconds * SAMPLE_RATE_HZ)
    regions = []
    for intent in INTENTS:
        left = budget
        for piece_start, piece_stop in _intent_pieces(recording, intent):
            take = min(piece_stop - piece_start, left)
            if take > 0:
                regions.append((piece_start, piece_start + take))
                left -= take
    return tuple(sorted(regions))


def _intent_pieces(recording: Recording, intent: Intent) -> list[Interval]:
    """Where ``intent`` lies in the first motion, in time order, each inside one span."""
    start, stop = recording.motions[0]
    runs = [
        (a + start, b + start)
        for label, a, b in label_runs(recording.labels[start:stop])
        if label == intent
    ]
    return allowed_intervals(recording, runs)


def query_regions(recording: Recording) -> tuple[Interval, ...]:
    """Samples of every motion after the first."""
    return recording.motions[1:]


@dataclass(frozen=True)
class OracleSplit:
    """A recording's query motions cut in two: ``extra`` (the first half, rounded down) and
    ``test`` (the rest).

    The oracle's windows come from ``extra`` and every method is scored on ``test``: real
    windows of the new recording that no classifier sees while scored are what a perfect
    generator of this context would make, so their gain over Self bounds any generator's.
    The cut falls between motions, never inside one, so an extra window and a test window
    share no sample.
    """

    extra: tuple[Interval, ...]
    test: tuple[Interval, ...]


def oracle_split(recording: Recording) -> OracleSplit | None:
    """The split of :class:`OracleSplit`, or None where the recording has fewer than two
    query motions (nothing to cut)."""
    query = query_regions(recording)
    if len(query) < 2:
        return None
    half = len(query) // 2
    return OracleSplit(extra=query[:half], test=query[half:])


def support_windows(
    recording: Recording, spec: WindowSpec = WindowSpec(), support_seconds: float | None = None
) -> Windows:
    """The support set's windows, or a :class:`WindowError` naming the intents it lacks.

    The support set must hold a window of every intent: a classifier cannot learn an intent
    it has never seen, and a generator cannot be prompted with it.
    """
    regions = support_regions(recording, support_seconds)
    support = extract_windows(recording, regions, spec)
    missing = [i.label for i in INTENTS if not (support.y == i).any()]
    if missing and support_seconds is not None:
        raise WindowError(_budget_problem(recording, spec, support_seconds, missing))
    if missing:
        start, stop = regions[0]
        raise WindowError(
            f"recording {recording.id!r}: its support set (samples {start}..{stop}) has no"
            f" {spec.length}-sample window of intent(s) {', '.join(missing)}"
        )
    return support


def split_support_query(
    recording: Recording, spec: WindowSpec = WindowSpec(), support_seconds: float | None = None
) -> SupportQuery:
    """Support and query windows, or a :class:`WindowError` saying why there are none."""
    if recording.n_motions < 2:
        raise WindowError(
            f"recording {recording.id!r} has {recording.n_motions} motion(s): the protocol needs"
            " a second motion for the query set"
        )
    support = support_windows(recording, spec, support_seconds)
    query = extract_windows(recording, query_regions(recording), spec)
    if len(query) == 0:
        raise WindowError(
            f"recording {recording.id!r}: its query set has no {spec.length}-sample window"
        )
    return SupportQuery(recording.id, support, query)


def minimum_support_seconds(recording: Recording, length: int) -> float | None:
    """The smallest budget giving every intent a ``length``-sample support window (None: none)."""
    longest = 0.0
    for intent in INTENTS:
        used, needed = 0, None
        for piece_start, piece_stop in _intent_pieces(recording, intent):
            size = piece_stop - piece_start
            if needed is None and size >= length:
                needed = used + length
            used += size
        if needed is None:
            return None
        longest = max(longest, needed / SAMPLE_RATE_HZ)
    return longest


def _budget_problem(
    recording: Recording, spec: WindowSpec, support_seconds: float, missing: list[str]
) -> str:
    minimum = minimum_support_seconds(recording, spec.length)
    problem = (
        f"recording {recording.id!r}: support_seconds={support_seconds} leaves no"
        f" {spec.length}-sample window of intent(s) {', '.join(missing)}"
    )
    if minimum is None:
        return (
            f"{problem}, and no budget would: a piece of one intent in its first motion is"
            f" shorter than window.length={spec.length}; use a shorter window (e.g."
            " window.length=64 prompt_length=38)"
        )
    return (
        f"{problem}: the minimum is support_seconds={minimum:g} for window.length={spec.length}"
        " (or use a shorter window, e.g. window.length=64 prompt_length=38)"
    )
