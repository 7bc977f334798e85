"""Reader for the CIIL electrode-shift dataset (LibEMG group), original ``ElectrodeShift`` layout.

``subject<k>/<folder>/R_<rep>_C_<class>.csv``: headerless CSVs of 8 raw Myo channels (int8
values, 200 Hz). ``root`` may be ``ElectrodeShift`` or a folder holding it. One recording per
subject x folder; each repetition's rest (class 2), open (1) and close (0) files form one motion.
``training`` was recorded before the armband was moved (session ``1``), every ``trial_<t>``
after (session ``2``, all trials of a subject share one shift); the folder is the condition.
"""

from __future__ import annotations

import re
from collections import defaultdict
from pathlib import Path

import numpy as np
import pandas as pd

from chatemg.data.envelope import MedianFilter, MyoEnvelope
from chatemg.data.raw_myo import conversion_meta, cycle_captures
from chatemg.data.stitch import recording_from_cycles
from chatemg.errors import DataError
from chatemg.intents import Intent
from chatemg.recording import N_CHANNELS, Recording, RecordingSet

DATASET = "ciil"
FOLDER = "ElectrodeShift"
CLASS_OF_INTENT = {Intent.RELAX: 2, Intent.OPEN: 1, Intent.CLOSE: 0}
BEFORE_SHIFT = "training"
_FILE = re.compile(r"^R_(\d+)_C_(\d+)\.csv$")


def read_ciil(
    root: str | Path,
    *,
    envelope: MyoEnvelope = MyoEnvelope(),
    filtering: MedianFilter = MedianFilter(),
    stitch: bool = True,
) -> RecordingSet:
    """Every subject x folder recording under ``root`` (see module doc)."""
    root = Path(root)
    if not root.is_dir():
        raise DataError(root, "folder does not exist")
    base = root / FOLDER if (root / FOLDER).is_dir() else root
    recordings = [
        _read_folder(folder, subject.name, envelope, filtering, stitch)
        for subject in sorted((p for p in base.iterdir() if p.is_dir()), key=_natural)
        for folder in sorted(f for f in subject.iterdir() if f.is_dir() and _rep_files(f))
    ]
    if not recordings:
        raise DataError(
            root, "no subject<k>/<folder>/R_<rep>_C_<class>.csv files (expected CIIL layout)"
        )
    return RecordingSet(recordings)


def _natural(path: Path) -> tuple[str, int]:
    """``subject2`` before ``subject10``."""
    match = re.match(r"^(.*?)(\d+)$", path.name)
    return (match.group(1), int(match.group(2))) if match else (path.name, -1)


def _rep_files(folder: Path) -> dict[tuple[int, int], Path]:
    found = {}
    for path in folder.iterdir():
        match = _FILE.match(path.name)
        if match:
            found[(int(match.group(1)), int(match.group(2)))] = path
    return found


def read_rep_csv(path: Path) -> np.ndarray:
    """Raw samples ``(n, 8)`` of one repetition file."""
    try:
        table = pd.read_csv(path, header=None)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise DataError(path, f"not a readable CSV ({exc.__class__.__name__})") from None
    if table.shape[1] != N_CHANNELS:
        raise DataError(path, f"expected {N_CHANNELS} columns, got {table.shape[1]}")
    values = table.apply(pd.to_numeric, errors="coerce").to_numpy(dtype=np.float64)
    bad = np.argwhere(~np.isfinite(values))
    if bad.size:
        row, column = (int(v) for v in bad[0])
        raise DataError(path, f"non-numeric or missing value at row {row + 1}, column {column}")
    return values.astype(np.int16)


def _read_folder(
    folder: Path, subject: str, envelope: MyoEnvelope, filtering: MedianFilter, stitch: bool
) -> Recording:
    by_rep: dict[int, dict[Intent, Path]] = defaultdict(dict)
    for (rep, klass), path in _rep_files(folder).items():
        for intent, wanted in CLASS_OF_INTENT.items():
            if klass == wanted:
                by_rep[rep][intent] = path
    captures = cycle_captures(folder, by_rep, read_rep_csv, envelope, filtering)
    return recording_from_cycles(
        rec_id=f"{subject}/{folder.name}",
        dataset=DATASET,
        subject=subject,
        session="1" if folder.name == BEFORE_SHIFT else "2",
        condition=folder.name,
        cycles=captures,
        stitch=stitch,
        meta={"block": folder.name, "path": str(folder), **conversion_meta(envelope, filtering)},
    )
