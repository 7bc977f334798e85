"""The recordings a job used, as an MLflow dataset: the UI's Dataset column and its filters.

A dataset is named by what it is (``<dataset>/<scenario>/<role>``), identified by a digest of
the recordings' content (envelopes and labels, in id order: the same files preprocessed
differently are a different dataset) and points at its source: the data folder it was read
from, or the embedded simulator.
"""

from __future__ import annotations

import hashlib
import json

from mlflow.entities import Dataset

from chatemg.recording import RecordingSet

DIGEST_LENGTH = 16  # MLflow keeps dataset digests of up to 36 characters


def recordings_digest(recordings: RecordingSet) -> str:
    """A hash of every recording's id, envelope and labels, in the set's order."""
    digest = hashlib.sha256()
    for recording in recordings:
        digest.update(recording.id.encode())
        digest.update(recording.envelope.astype("<i2").tobytes())
        digest.update(recording.labels.astype("<i1").tobytes())
    return digest.hexdigest()[:DIGEST_LENGTH]


def recordings_dataset(recordings: RecordingSet, name: str, root: str | None) -> Dataset:
    """``recordings`` as an MLflow dataset entity read from ``root`` (None: the simulator)."""
    if root is None:
        source_type, source = "code", {"generator": "chatemg.data.simulated"}
    else:
        source_type, source = "local", {"uri": str(root)}
    profile = {
        "recordings": len(recordings),
        "subjects": len({r.subject for r in recordings}),
        "samples": int(sum(len(r.labels) for r in recordings)),
        "ids": list(recordings.ids),
    }
    return Dataset(
        name=name,
        digest=recordings_digest(recordings),
        source_type=source_type,
        source=json.dumps(source),
        profile=json.dumps(profile),
    )
