"""Reader for the Myo Armband Dataset (Côté-Allard et al., IEEE TNSRE 2019), original layout.

``<Part>/<Subject>/<block>/classe_<i>.dat`` where ``<Part>`` is ``EvaluationDataset`` or
``PreTrainingDataset``; ``root`` may be the folder that holds the parts or one part itself.
Each ``.dat`` is raw little-endian int16 with 8 interleaved channels holding the Myo's int8
values at 200 Hz; ``i % 7`` is the gesture and ``i // 7`` the cycle. One recording per subject x
block; each cycle's rest (gesture 0), open (6) and close (5) files form one motion.
Subjects are named ``<Part>/<Subject>`` because the two parts hold different people under the
same folder names. All blocks come from one donning, so session is ``1`` and the block name is
the condition (the condition scenario trains on ``training0``, infers on ``Test0``/``Test1``).
"""

from __future__ import annotations

import re
from collections import defaultdict
from pathlib import Path

import numpy as np

from chatemg.data.envelope import MedianFilter, MyoEnvelope
from chatemg.data.raw_myo import conversion_meta, cycle_captures
from chatemg.data.stitch import recording_from_cycles
from chatemg.errors import DataError
from chatemg.intents import Intent
from chatemg.recording import N_CHANNELS, Recording, RecordingSet

DATASET = "myoarmband"
PARTS = ("EvaluationDataset", "PreTrainingDataset")
N_GESTURES = 7
GESTURE_OF_INTENT = {Intent.RELAX: 0, Intent.OPEN: 6, Intent.CLOSE: 5}
SESSION = "1"
_FILE = re.compile(r"^classe_(\d+)\.dat$")
_BYTES_PER_SAMPLE = 2 * N_CHANNELS


def read_myoarmband(
    root: str | Path,
    *,
    envelope: MyoEnvelope = MyoEnvelope(),
    filtering: MedianFilter = MedianFilter(),
    stitch: bool = True,
) -> RecordingSet:
    """Every subject x block recording under ``root`` (see module doc)."""
    root = Path(root)
    if not root.is_dir():
        raise DataError(root, "folder does not exist")
    parts = [root / p for p in PARTS if (root / p).is_dir()] or [root]
    recordings = [
        _read_block(block, part.name, subject.name, envelope, filtering, stitch)
        for part in parts
        for subject in sorted(p for p in part.iterdir() if p.is_dir())
        for block in sorted(b for b in subject.iterdir() if b.is_dir() and _dat_files(b))
    ]
    if not recordings:
        raise DataError(
            root, "no <Subject>/<block>/classe_<i>.dat files (expected the Myo Armband layout)"
        )
    return RecordingSet(recordings)


def _dat_files(block: Path) -> dict[int, Path]:
    found = {}
    for path in block.iterdir():
        match = _FILE.match(path.name)
        if match:
            found[int(match.group(1))] = path
    return found


def read_dat(path: Path) -> np.ndarray:
    """Raw samples ``(n, 8)`` of one ``.dat`` file."""
    size = path.stat().st_size
    if size % _BYTES_PER_SAMPLE:
        raise DataError(
            path,
            f"size {size} bytes is not a multiple of {_BYTES_PER_SAMPLE} (8 x int16): truncated",
        )
    return np.fromfile(path, dtype="<i2").reshape(-1, N_CHANNELS)


def _read_block(
    block: Path,
    part: str,
    subject: str,
    envelope: MyoEnvelope,
    filtering: MedianFilter,
    stitch: bool,
) -> Recording:
    by_cycle: dict[int, dict[Intent, Path]] = defaultdict(dict)
    for index, path in _dat_files(block).items():
        for intent, gesture in GESTURE_OF_INTENT.items():
            if index % N_GESTURES == gesture:
                by_cycle[index // N_GESTURES][intent] = path
    captures = cycle_captures(block, by_cycle, read_dat, envelope, filtering)
    return recording_from_cycles(
        rec_id=f"{part}/{subject}/{block.name}",
        dataset=DATASET,
        subject=f"{part}/{subject}",
        session=SESSION,
        condition=block.name,
        cycles=captures,
        stitch=stitch,
        meta={
            "part": part,
            "block": block.name,
            "path": str(block),
            **conversion_meta(envelope, filtering),
        },
    )
