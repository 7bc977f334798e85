"""The recording model every part of chatemg shares.

A :class:`Recording` is one capture in the authors' protocol: an 8-channel envelope at 100 Hz
binned to 0..999, a per-sample intent label, and the structure that the adaptation protocol
needs - where each open-relax-close *motion* lies (support = the first, query = the rest),
which pieces were captured separately (*segments*), and where a window may be cut (*spans*:
a continuous capture, or a stitched motion whose pieces were joined on purpose).

A :class:`RecordingSet` is an ordered collection with a pandas ``description`` table (one
row per recording), so scenarios select recordings by metadata instead of by index logic.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, NamedTuple, overload

import numpy as np
import pandas as pd

from chatemg.intents import INTENTS, LABEL_CODES

N_CHANNELS = 8
SAMPLE_RATE_HZ = 100
VALUE_MAX = 999

Interval = tuple[int, int]

#: Columns every description table has, even an empty one.
DESCRIPTION = (
    "id",
    "dataset",
    "subject",
    "session",
    "condition",
    "n_samples",
    "n_motions",
    "simulated",
    "stitched",
)


class Segment(NamedTuple):
    """A contiguous piece of the recording that comes from one capture (one file).

    ``start``/``stop`` index the recording; ``capture`` names the source capture and
    ``offset`` is where this piece begins inside it. A file placed in several pieces is several
    segments of one capture, which is how generator training reassembles it whole.
    """

    start: int
    stop: int
    capture: str
    offset: int


@dataclass(frozen=True, eq=False)
class Recording:
    """One recording: envelope, labels, protocol structure and metadata (see module doc)."""

    id: str
    dataset: str
    subject: str
    session: str
    condition: str
    envelope: np.ndarray
    labels: np.ndarray
    motions: tuple[Interval, ...]
    segments: tuple[Segment, ...]
    spans: tuple[Interval, ...]
    simulated: bool = False
    meta: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        env, lab = self.envelope, self.labels
        if env.ndim != 2 or env.shape[1] != N_CHANNELS:
            raise ValueError(f"{self.id}: envelope must be (T, {N_CHANNELS}), got {env.shape}")
        if not np.issubdtype(env.dtype, np.integer):
            raise ValueError(f"{self.id}: envelope must hold integers, got {env.dtype}")
        if env.size and (env.min() < 0 or env.max() > VALUE_MAX):
            raise ValueError(f"{self.id}: envelope values must lie in 0..{VALUE_MAX}")
        if lab.shape != (env.shape[0],):
            raise ValueError(f"{self.id}: labels must be ({env.shape[0]},), got {lab.shape}")
        unknown = set(np.unique(lab).tolist()) - LABEL_CODES
        if unknown:
            raise ValueError(f"{self.id}: unknown label codes {sorted(unknown)}")
        _check_tiling(self.id, "segments", [(s.start, s.stop) for s in self.segments], len(lab))
        _check_tiling(self.id, "spans", list(self.spans), len(lab))
        cuts = {s.start for s in self.segments}
        if not {a for a, _ in self.spans} <= cuts:
            raise ValueError(f"{self.id}: every span must start at a segment boundary")
        if not self.motions:
            raise ValueError(f"{self.id}: a recording needs at least one complete motion")
        previous_stop = 0
        for start, stop in self.motions:
            if not previous_stop <= start < stop <= len(lab):
                raise ValueError(f"{self.id}: motions must be ordered, disjoint, inside the data")
            previous_stop = stop

    @property
    def n_samples(self) -> int:
        return int(self.labels.shape[0])

    @property
    def n_motions(self) -> int:
        return len(self.motions)

    def samples_per_intent(self) -> dict[str, int]:
        """How many samples carry each intent (``relax``, ``open``, ``close``)."""
        counts = np.bincount(self.labels[self.labels >= 0], minlength=len(INTENTS))
        return {intent.label: int(counts[intent]) for intent in INTENTS}

    def describe(self) -> dict[str, Any]:
        """One row of the collection's description table."""
        return {
            "id": self.id,
            "dataset": self.dataset,
            "subject": self.subject,
            "session": self.session,
            "condition": self.condition,
            "n_samples": self.n_samples,
            "n_motions": self.n_motions,
            "simulated": self.simulated,
            "stitched": bool(self.meta.get("stitched", False)),
            **{k: _scalar(v) for k, v in self.meta.items() if _scalar(v) is not None},
        }


def _scalar(value: Any) -> str | int | float | bool | None:
    """A metadata value as a table cell, or None for nested values (kept in ``meta`` only)."""
    if isinstance(value, np.generic):
        value = value.item()
    return value if isinstance(value, str | int | float | bool) else None


def _check_tiling(rec_id: str, what: str, intervals: list[Interval], length: int) -> None:
    """Intervals must cover ``[0, length)`` in order, without gaps or overlaps."""
    position = 0
    for start, stop in intervals:
        if start != position or stop <= start:
            raise ValueError(f"{rec_id}: {what} must tile the recording in order")
        position = stop
    if position != length:
        raise ValueError(f"{rec_id}: {what} cover {position} of {length} samples")


class RecordingSet(Sequence[Recording]):
    """An ordered, id-unique collection of recordings with a metadata table.

    Simulated and real recordings are never mixed in one set: every table built from a set
    can then say truthfully whether its numbers come from simulated data.
    """

    def __init__(self, recordings: Iterable[Recording]) -> None:
        self._recordings = tuple(recordings)
        self._index = {r.id: i for i, r in enumerate(self._recordings)}
        if len(self._index) != len(self._recordings):
            seen: set[str] = set()
            dup = next(r.id for r in self._recordings if r.id in seen or seen.add(r.id))
            raise ValueError(f"duplicate recording id {dup!r}")
        if len({r.simulated for r in self._recordings}) > 1:
            raise ValueError("simulated and real recordings cannot be mixed in one set")

    @overload
    def __getitem__(self, key: int | str) -> Recording: ...
    @overload
    def __getitem__(self, key: slice) -> RecordingSet: ...
    def __getitem__(self, key: int | str | slice) -> Recording | RecordingSet:
        if isinstance(key, str):
            return self._recordings[self._index[key]]
        if isinstance(key, slice):
            return RecordingSet(self._recordings[key])
        return self._recordings[key]

    def __len__(self) -> int:
        return len(self._recordings)

    def __iter__(self) -> Iterator[Recording]:
        return iter(self._recordings)

    def __contains__(self, key: object) -> bool:
        if isinstance(key, str):
            return key in self._index
        return key in self._recordings

    @property
    def ids(self) -> tuple[str, ...]:
        return tuple(self._index)

    @property
    def simulated(self) -> bool:
        """True when the set holds simulated recordings (it never holds both kinds)."""
        return bool(self._recordings) and self._recordings[0].simulated

    @property
    def description(self) -> pd.DataFrame:
        """One row per recording: id, dataset, subject, session, condition, sizes, metadata."""
        return pd.DataFrame(
            [r.describe() for r in self._recordings], columns=None if self else DESCRIPTION
        )

    def select_pairs(self, pairs: Sequence[str]) -> RecordingSet:
        """:meth:`select` from command-line pairs ``["session=1", "subject=a,b"]``."""
        filters: dict[str, list[str]] = {}
        for pair in pairs:
            key, sep, value = pair.partition("=")
            if not sep:
                raise ValueError(f"selection {pair!r} is not key=value[,value...]")
            filters.setdefault(key, []).extend(value.split(","))
        return self.select(**filters)

    def select(self, **filters: Any) -> RecordingSet:
        """Recordings whose description matches every filter.

        A filter value is one value or a list of accepted values, compared as strings so
        that config files can write ``session: 1`` or ``session: "1"`` alike.
        """
        table = self.description
        mask = np.ones(len(self), dtype=bool)
        for column, wanted in filters.items():
            if column not in table.columns:
                raise KeyError(f"no metadata column {column!r}; have {sorted(table.columns)}")
            values = wanted if isinstance(wanted, list | tuple | set) else [wanted]
            mask &= table[column].astype(str).isin([str(v) for v in values]).to_numpy()
        return RecordingSet(r for r, keep in zip(self._recordings, mask, strict=True) if keep)

    def subset(self, ids: Iterable[str]) -> RecordingSet:
        """The recordings with these ids, in the given order."""
        return RecordingSet(self[i] for i in ids)
