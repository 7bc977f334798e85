"""The adaptation protocol's split of one recording: support = first motion, query = the rest.

This is the paper's few-shot setting: a classifier (or a generator's prompt) may see only the
first open-relax-close motion of a new recording and is scored on the motions after it.
"""

from __future__ import annotations

from dataclasses import dataclass

from chatemg.errors import WindowError
from chatemg.intents import INTENTS
from chatemg.protocol.windows import Windows, WindowSpec, extract_windows
from chatemg.recording import Interval, Recording


@dataclass(frozen=True)
class SupportQuery:
    """Windows of one recording's support set and of its query set."""

    recording_id: str
    support: Windows
    query: Windows


def support_region(recording: Recording) -> Interval:
    """Samples of the first motion."""
    return recording.motions[0]


def query_regions(recording: Recording) -> tuple[Interval, ...]:
    """Samples of every motion after the first."""
    return recording.motions[1:]


def split_support_query(recording: Recording, spec: WindowSpec = WindowSpec()) -> SupportQuery:
    """Support and query windows, or a :class:`WindowError` saying why there are none.

    The support set must hold a window of every intent: a classifier cannot learn an intent
    it has never seen, and a generator cannot be prompted with it.
    """
    if recording.n_motions < 2:
        raise WindowError(
            f"recording {recording.id!r} has {recording.n_motions} motion(s): the protocol needs"
            " a second motion for the query set"
        )
    support = extract_windows(recording, [support_region(recording)], spec)
    query = extract_windows(recording, query_regions(recording), spec)
    missing = [i.label for i in INTENTS if not (support.y == i).any()]
    if missing:
        start, stop = support_region(recording)
        raise WindowError(
            f"recording {recording.id!r}: its support set (samples {start}..{stop}) has no"
            f" {spec.length}-sample window of intent(s) {', '.join(missing)}"
        )
    if len(query) == 0:
        raise WindowError(
            f"recording {recording.id!r}: its query set has no {spec.length}-sample window"
        )
    return SupportQuery(recording.id, support, query)
