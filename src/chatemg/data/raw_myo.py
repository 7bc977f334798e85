"""Shared steps for datasets that store raw Myo samples (200 Hz, int8 values) per gesture file.

Each file is checked, converted to the envelope and median-filtered *on its own*, as the
data recipe asks, so that DC removal and filter edges never mix two captures.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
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


def conversion_meta(envelope: MyoEnvelope, filtering: MedianFilter) -> dict[str, object]:
    """Every parameter of the raw-to-envelope conversion, for the recording's metadata."""
    return {"conversion": {"envelope": envelope.params(), "median_filter": filtering.params()}}


def cycle_captures(
    folder: Path,
    files: Mapping[int, Mapping[Intent, Path]],
    read: Callable[[Path], np.ndarray],
    envelope: MyoEnvelope,
    filtering: MedianFilter,
) -> list[dict[Intent, Capture]]:
    """The captures of every cycle (repetition) of ``folder`` that has a file for every intent,
    in cycle order, each file read by ``read`` and converted on its own; a folder without one
    complete cycle is a :class:`DataError`: a recording needs at least one whole motion."""
    needed = {Intent.RELAX, Intent.OPEN, Intent.CLOSE}
    complete = [files[c] for c in sorted(files) if needed <= set(files[c])]
    if not complete:
        raise DataError(folder, "no complete motion (no cycle has rest, open and close files)")
    return [
        {
            intent: Capture(
                name=path.name, envelope=filtering(envelope(check_raw(path, read(path))))
            )
            for intent, path in cycle.items()
        }
        for cycle in complete
    ]
