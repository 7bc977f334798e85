"""Reader for the authors' per-recording CSV format (docs/method.md section 10).

A folder of CSV files, one per recording, at 100 Hz: an unnamed index column, ``gt`` (the
cued intent), ``time_elapsed``, ``current_time``, ``current_task`` and ``emg0``..``emg7``
(envelope integers). Other columns may appear (e.g. a motor position) and are ignored. An
optional manifest ``recordings.csv`` in the folder names each file's subject, session and
condition (columns ``path, subject, session, condition``, paths relative to the folder); without
one, every CSV below the folder is a recording whose subject is its parent folder's name.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pandas as pd

from chatemg.data.envelope import MedianFilter
from chatemg.data.motions import find_motions
from chatemg.errors import DataError
from chatemg.intents import LABEL_CODES
from chatemg.recording import N_CHANNELS, VALUE_MAX, Recording, RecordingSet, Segment

DATASET = "chatemg_csv"
MANIFEST = "recordings.csv"
MANIFEST_COLUMNS = ("path", "subject", "session", "condition")
EMG_COLUMNS = tuple(f"emg{c}" for c in range(N_CHANNELS))
UNKNOWN = "unknown"


class DataWarning(UserWarning):
    """Input that chatemg repairs (and says so) instead of rejecting."""


def read_chatemg_csv(
    root: str | Path, *, filtering: MedianFilter = MedianFilter(), manifest: str = MANIFEST
) -> RecordingSet:
    """Every recording under ``root`` (a folder, or a single CSV file)."""
    root = Path(root)
    if root.is_file():
        entries = [(root, root.parent.name, UNKNOWN, UNKNOWN)]
        base = root.parent
    else:
        entries = _list_recordings(root, manifest)
        base = root
    recordings = []
    for path, subject, session, condition in entries:
        rec_id = path.relative_to(base).with_suffix("").as_posix()
        recordings.append(
            read_recording(path, rec_id, subject, session, condition, filtering=filtering)
        )
    return RecordingSet(recordings)


def _list_recordings(root: Path, manifest: str) -> list[tuple[Path, str, str, str]]:
    if not root.is_dir():
        raise DataError(root, "folder does not exist")
    manifest_path = root / manifest
    if manifest_path.is_file():
        return _read_manifest(manifest_path)
    files = sorted(p for p in root.rglob("*.csv") if p.name != manifest)
    if not files:
        raise DataError(root, "no recording CSV files found (expected the authors' format)")
    return [(p, p.parent.name, UNKNOWN, UNKNOWN) for p in files]


def _read_manifest(path: Path) -> list[tuple[Path, str, str, str]]:
    table = pd.read_csv(path, dtype=str, keep_default_na=False)
    missing = [c for c in MANIFEST_COLUMNS if c not in table.columns]
    if missing:
        raise DataError(path, f"manifest lacks column(s) {', '.join(missing)}")
    if table.empty:
        raise DataError(path, "manifest lists no recordings")
    entries = []
    for row in table.itertuples(index=False):
        file = path.parent / row.path
        if not file.is_file():
            raise DataError(path, f"listed recording {row.path!r} does not exist")
        entries.append((file, row.subject, row.session or UNKNOWN, row.condition or UNKNOWN))
    return entries


def read_recording(
    path: Path,
    rec_id: str,
    subject: str,
    session: str = UNKNOWN,
    condition: str = UNKNOWN,
    *,
    filtering: MedianFilter = MedianFilter(),
) -> Recording:
    """One authors'-format CSV as a recording (one continuous capture)."""
    try:
        table = pd.read_csv(path, index_col=0)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise DataError(path, f"not a readable CSV ({exc.__class__.__name__})") from None
    if "gt" not in table.columns:
        raise DataError(path, "no 'gt' (intent label) column")
    absent = [c for c in EMG_COLUMNS if c not in table.columns]
    if absent:
        raise DataError(path, f"needs columns emg0..emg7, lacks {', '.join(absent)}")
    if table.empty:
        raise DataError(path, "has no rows")
    labels = _numeric_column(path, table, "gt")
    if np.any(labels != np.round(labels)) or not set(np.unique(labels).astype(int)) <= (
        LABEL_CODES
    ):
        bad = sorted(set(np.unique(labels).tolist()) - {float(c) for c in LABEL_CODES})
        raise DataError(path, f"unknown label codes in 'gt': {bad[:5]} (expected 0, 1, 2)")
    emg = np.column_stack([_numeric_column(path, table, c) for c in EMG_COLUMNS])
    outside = int(np.count_nonzero((emg < 0) | (emg > VALUE_MAX)))
    if outside:
        warnings.warn(
            f"{path}: {outside} emg values outside 0..{VALUE_MAX} clipped", DataWarning, 2
        )
    envelope = filtering(np.clip(np.rint(emg), 0, VALUE_MAX))
    labels = labels.astype(np.int8)
    motions = find_motions(labels)
    if not motions:
        raise DataError(path, "no complete open-relax-close motion in 'gt'")
    return Recording(
        id=rec_id,
        dataset=DATASET,
        subject=str(subject),
        session=str(session),
        condition=str(condition),
        envelope=envelope,
        labels=labels,
        motions=motions,
        segments=(Segment(0, len(labels), path.name, 0),),
        spans=((0, len(labels)),),
        meta={"path": str(path), "median_kernel": filtering.kernel, "median_edge": filtering.edge},
    )


def _numeric_column(path: Path, table: pd.DataFrame, column: str) -> np.ndarray:
    """The column as floats; non-numeric or missing values are an error naming the row."""
    values = pd.to_numeric(table[column], errors="coerce").to_numpy(dtype=np.float64)
    bad = np.flatnonzero(~np.isfinite(values))
    if bad.size:
        row = int(bad[0])
        raise DataError(
            path,
            f"column {column!r} has {bad.size} non-numeric or missing value(s), first at data row"
            f" {row + 1} ({table[column].iloc[row]!r})",
        )
    return values
