"""Cutting recordings into classifier windows and generator training chunks.

A window's label is the label of its last sample: an online classifier is asked "what is
the intent now?", so the windows ending just after a change of intent - the hard ones - are
kept unless ``single_intent`` asks for windows of one intent only. A window never crosses the
edge of a *span* (a continuous capture or a stitched motion), so it never bridges a gap
between separately captured files. Generator chunks are stricter still: single-intent runs
inside one original capture, never stitched.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from chatemg.data.motions import label_runs
from chatemg.intents import Intent
from chatemg.paper import WINDOW_LENGTH, WINDOW_STRIDE
from chatemg.recording import N_CHANNELS, Interval, Recording

#: The shortest chunk a generator trains on: one window of the paper's length and its next step.
MIN_CHUNK_LENGTH = WINDOW_LENGTH + 1


@dataclass(frozen=True)
class WindowSpec:
    """How windows are cut: ``length`` samples every ``stride`` samples."""

    length: int = WINDOW_LENGTH
    stride: int = WINDOW_STRIDE
    single_intent: bool = False

    def __post_init__(self) -> None:
        if self.length < 1 or self.stride < 1:
            raise ValueError(f"window length and stride must be >= 1, got {self}")


@dataclass(frozen=True)
class Windows:
    """Windows ``x`` (N, length, 8) int16, labels ``y`` (N,) and each one's last sample index."""

    x: np.ndarray
    y: np.ndarray
    ends: np.ndarray

    def __len__(self) -> int:
        return int(self.y.shape[0])

    @staticmethod
    def empty(length: int) -> Windows:
        return Windows(
            x=np.zeros((0, length, N_CHANNELS), dtype=np.int16),
            y=np.zeros(0, dtype=np.int8),
            ends=np.zeros(0, dtype=np.int64),
        )

    @staticmethod
    def concatenate(parts: Iterable[Windows], length: int) -> Windows:
        parts = [p for p in parts if len(p)]
        if not parts:
            return Windows.empty(length)
        return Windows(
            x=np.concatenate([p.x for p in parts]),
            y=np.concatenate([p.y for p in parts]),
            ends=np.concatenate([p.ends for p in parts]),
        )


def allowed_intervals(recording: Recording, regions: Iterable[Interval]) -> list[Interval]:
    """The parts of ``regions`` inside one span each: where a window may lie whole."""
    pieces = []
    for start, stop in regions:
        for span_start, span_stop in recording.spans:
            a, b = max(start, span_start), min(stop, span_stop)
            if a < b:
                pieces.append((a, b))
    return pieces


def extract_windows(
    recording: Recording, regions: Iterable[Interval], spec: WindowSpec = WindowSpec()
) -> Windows:
    """Every window of ``spec`` that lies whole in one region and one span.

    Windows start at each allowed interval's first sample and every ``stride`` after; those
    whose last sample carries no intent (``Intent.NONE``) are dropped, and so are windows
    holding more than one intent when ``spec.single_intent`` is set.
    """
    parts = []
    for start, stop in allowed_intervals(recording, regions):
        if stop - start < spec.length:
            continue
        starts = np.arange(start, stop - spec.length + 1, spec.stride)
        ends = starts + spec.length - 1
        labels = recording.labels[ends]
        keep = labels != Intent.NONE
        if spec.single_intent:
            view = np.lib.stride_tricks.sliding_window_view(recording.labels, spec.length)
            keep &= (view[starts] == labels[:, None]).all(axis=1)
        starts, ends = starts[keep], ends[keep]
        if starts.size == 0:
            continue
        view = np.lib.stride_tricks.sliding_window_view(recording.envelope, spec.length, axis=0)
        parts.append(
            Windows(
                x=np.ascontiguousarray(view[starts].transpose(0, 2, 1)),
                y=recording.labels[ends].copy(),
                ends=ends,
            )
        )
    return Windows.concatenate(parts, spec.length)


def single_intent_mask(recording: Recording, windows: Windows) -> np.ndarray:
    """Which of ``recording``'s ``windows`` hold one intent only (every sample its label's)."""
    if len(windows) == 0:
        return np.zeros(0, dtype=bool)
    length = windows.x.shape[1]
    steps = windows.ends[:, None] - np.arange(length)[::-1]
    return (recording.labels[steps] == windows.y[:, None]).all(axis=1)


def intent_chunks(
    recording: Recording,
    intent: Intent,
    min_length: int = MIN_CHUNK_LENGTH,
    regions: Iterable[Interval] | None = None,
) -> list[np.ndarray]:
    """Single-intent runs ``(n >= min_length, 8)`` inside one original capture each.

    Pieces of one capture that a layout placed apart are put back together first, so a 5 s
    capture yields one 5 s chunk, however it was cut.
    With ``regions`` only samples inside them count (e.g. the query motions), which is how
    whole-capture windows are cut from a part of a stitched recording.
    """
    inside = None
    if regions is not None:
        inside = np.zeros(len(recording.labels), dtype=bool)
        for start, stop in regions:
            inside[start:stop] = True
    chunks = []
    for index in _capture_indices(recording):
        for piece in _true_runs(index, inside):
            labels = recording.labels[piece]
            for label, start, stop in label_runs(labels):
                if label == intent and stop - start >= min_length:
                    chunks.append(recording.envelope[piece[start:stop]])
    return chunks


def _capture_indices(recording: Recording) -> list[np.ndarray]:
    """Sample indices of each capture's contiguous pieces, joined in capture order."""
    by_capture = defaultdict(list)
    for segment in recording.segments:
        by_capture[segment.capture].append(segment)
    joined = []
    for pieces in by_capture.values():
        pieces.sort(key=lambda s: s.offset)
        run = [pieces[0]]
        for piece in pieces[1:]:
            previous = run[-1]
            if piece.offset != previous.offset + (previous.stop - previous.start):
                joined.append(_indices(run))
                run = []
            run.append(piece)
        joined.append(_indices(run))
    return joined


def _indices(pieces: list) -> np.ndarray:
    return np.concatenate([np.arange(p.start, p.stop) for p in pieces])


def _true_runs(index: np.ndarray, inside: np.ndarray | None) -> list[np.ndarray]:
    """``index`` split into the runs whose samples are all ``inside`` (all of it if None)."""
    if inside is None:
        return [index]
    keep = inside[index]
    edges = np.flatnonzero(np.diff(keep.astype(np.int8))) + 1
    return [run for run in np.split(index, edges) if run.size and inside[run[0]]]


def chunk_windows(chunks: Iterable[np.ndarray], length: int, stride: int) -> np.ndarray:
    """Windows ``(N, length, 8)`` cut every ``stride`` samples from each chunk.

    Generator quality is measured on these: they come from whole captures, never across the
    joints of a stitched motion.
    """
    parts = [
        np.lib.stride_tricks.sliding_window_view(c, length, axis=0)[_starts(c, length, stride)]
        for c in chunks
        if len(c) >= length
    ]
    if not parts:
        return np.zeros((0, length, N_CHANNELS), dtype=np.int16)
    return np.ascontiguousarray(np.concatenate(parts).transpose(0, 2, 1))


def _starts(chunk: np.ndarray, length: int, stride: int) -> np.ndarray:
    """The first sample of each window cut from ``chunk``: every ``stride``, the last one
    ending inside it."""
    return np.arange(0, len(chunk) - length + 1, stride)


def chunk_window_origins(chunks: Iterable[np.ndarray], length: int, stride: int) -> np.ndarray:
    """``(N, 2)`` (chunk index, first sample) of each window :func:`chunk_windows` cuts from
    the same arguments, in its order: which windows share samples, so that a real window is
    never scored against a neighbour that contains it (the real-vs-real reference)."""
    parts = [
        np.column_stack((np.full(len(starts), index), starts))
        for index, c in enumerate(chunks)
        if len(c) >= length
        for starts in [_starts(c, length, stride)]
    ]
    return np.concatenate(parts) if parts else np.zeros((0, 2), dtype=np.int64)


def balanced(windows: Windows, seed: int) -> Windows:
    """Every window of ``windows`` once, plus copies drawn with replacement (seeded) of the
    windows of each smaller intent until it has as many as the largest intent.

    The support set's windows and order are kept: each copy sits right after its original,
    so the transformer's validation split (a contiguous run per intent, see
    :mod:`chatemg.classifiers.transformer`) shares copies with training only at its ends, as
    it shares overlapping neighbours. Intents absent from ``windows`` stay absent.
    """
    labels, counts = np.unique(windows.y, return_counts=True)
    rng = np.random.default_rng(seed)
    extra = [
        rng.choice(np.flatnonzero(windows.y == label), size=counts.max() - count, replace=True)
        for label, count in zip(labels, counts, strict=True)
    ]
    index = np.sort(np.concatenate([np.arange(len(windows)), *extra]), kind="stable")
    return Windows(windows.x[index], windows.y[index], windows.ends[index])
