"""Shared steps for datasets that store raw Myo samples (200 Hz, int8 values) per gesture file.

Each file is checked, converted to the envelope and median-filtered *on its own*, as the
data recipe asks, so that DC removal and filter edges never mix two captures.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np

from chatemg.data.envelope import MedianFilter, MyoEnvelope
from chatemg.data.stitch import Capture
from chatemg.errors import DataError
from chatemg.intents import Intent
from chatemg.recording import N_CHANNELS

INT8_MIN, INT8_MAX = -128, 127


def check_raw(path: Path, raw: np.ndarray) -> np.ndarray:
    """Raw samples ``(n, 8)`` in the int8 range, or a :class:`DataError` naming the file."""
    if raw.ndim != 2 or raw.shape[1] != N_CHANNELS:
        raise DataError(path, f"expected {N_CHANNELS} channels, got shape {raw.shape}")
    if raw.shape[0] == 0:
        raise DataError(path, "holds no samples")
    low, high = int(raw.min()), int(raw.max())
    if low < INT8_MIN or high > INT8_MAX:
        raise DataError(path, f"values span {low}..{high}, outside the Myo's int8 range -128..127")
    return raw


def capture_from_raw(
    path: Path, raw: np.ndarray, envelope: MyoEnvelope, filtering: MedianFilter
) -> Capture:
    """One file's envelope as a capture named by its file name."""
    return Capture(name=path.name, envelope=filtering(envelope(check_raw(path, raw))))


def conversion_meta(envelope: MyoEnvelope, filtering: MedianFilter) -> dict[str, object]:
    """Every parameter of the raw-to-envelope conversion, for the recording's metadata."""
    return {"conversion": {"envelope": envelope.params(), "median_filter": filtering.params()}}


def complete_cycles(
    files: Mapping[int, Mapping[Intent, Path]],
) -> list[tuple[int, Mapping[Intent, Path]]]:
    """Cycles (repetitions) that have a file for every intent, in cycle order."""
    needed = {Intent.RELAX, Intent.OPEN, Intent.CLOSE}
    return [(c, files[c]) for c in sorted(files) if needed <= set(files[c])]
