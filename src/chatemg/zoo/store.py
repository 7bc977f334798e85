"""A content-addressed store of trained generators, so a sweep trains each one once.

A benchmark sweep runs many jobs (classifiers x methods) over the same scenario folds; each
needs the same three per-intent generators. The key of a trained generator is a hash of
everything that determines it - the generator's config, the intent, the seed and a digest of
the exact training chunks (so a change of data selection or preprocessing is a new key) - and
its files are written to a temporary folder then renamed into place, so a reader never sees a
half-written model, even when parallel jobs train the same key at once. Each entry's
``meta.json`` also holds a digest of its files, so an entry that arrives from elsewhere (the
tracking server, :mod:`chatemg.zoo.registry`) is checked before it is served.

The store keeps a log of what happened to its models (``.log.jsonl``, one JSON object a line:
when, which job on which host, what, which key; :meth:`GeneratorStore.note`), so that who
trained a model, who waited for it and who loaded it can be read back after parallel jobs
(``benchmarks/cluster_check.sh`` counts the trainings of two SLURM jobs from it).
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import socket
import uuid
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager, suppress
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
from filelock import FileLock, Timeout

from chatemg.errors import ChatEMGError
from chatemg.provenance import job_label

META = "meta.json"
FILES_DIGEST = "files_sha256"
LOG = ".log.jsonl"  # the store's own log (module doc); a dot: not an entry


class StoreIntegrityError(ChatEMGError):
    """An entry whose content does not match the key it is offered under."""


class StoreBusy(ChatEMGError):
    """Another job is making the entry asked of a store that does not wait for it."""


def chunks_digest(chunks: Sequence[np.ndarray]) -> str:
    """A hash of the chunks' shapes, dtypes and values, in order."""
    digest = hashlib.sha256()
    for chunk in chunks:
        array = np.ascontiguousarray(chunk)
        digest.update(f"{array.shape}{array.dtype}".encode())
        digest.update(array.tobytes())
    return digest.hexdigest()


def content_key(payload: Mapping[str, Any]) -> str:
    """A stable hash of a JSON-able mapping (keys sorted, so order never matters)."""
    text = json.dumps(payload, sort_keys=True, default=str, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:32]


def files_digest(folder: Path) -> str:
    """A hash of every file of an entry but its ``meta.json`` (relative names and bytes)."""
    digest = hashlib.sha256()
    for path in sorted(p for p in Path(folder).rglob("*") if p.is_file() and p.name != META):
        digest.update(path.relative_to(folder).as_posix().encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


TRAINING = ".training"  # interrupted trainings' checkpoints, never served as entries


class GeneratorStore:
    """Trained generators under ``root/<key>/`` with a ``meta.json`` describing each.

    ``wait=False`` (see :meth:`without_waiting`) raises :class:`StoreBusy` where a waiting
    store would block on another job's lock.
    """

    def __init__(self, root: str | Path, wait: bool = True) -> None:
        self.root = Path(root)
        self.wait = wait

    def without_waiting(self) -> GeneratorStore:
        """The same store, raising :class:`StoreBusy` instead of waiting for another job.

        A job with other work to do (another intent's model, another recording's windows)
        does that first and comes back for the busy entry later: two jobs of one scenario then
        share its training and sampling, where a waiting store would have one of them follow
        the other in lockstep, idle.
        """
        return GeneratorStore(self.root, wait=False)

    def note(self, event: str, key: str, **details: Any) -> None:
        """Append one line to the store's log: the time, this job (:func:`job_label`), host and
        process, ``event`` (``training``, ``trained``, ``loaded``, ...), ``key`` and ``details``.

        One ``write`` of one line to a file opened for appending, so lines of parallel jobs
        on one machine never interleave (on a network file system appends from two nodes
        may). A log that cannot be written is skipped: it records, it never stops a job.
        """
        line = {
            "time": datetime.now(UTC).isoformat(timespec="milliseconds"),
            "job": job_label(),
            "host": socket.gethostname(),
            "pid": os.getpid(),
            "event": event,
            "key": key,
            **details,
        }
        with suppress(OSError):
            self.root.mkdir(parents=True, exist_ok=True)
            descriptor = os.open(self.root / LOG, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
            try:
                os.write(descriptor, (json.dumps(line, default=str) + "\n").encode())
            finally:
                os.close(descriptor)

    def log(self) -> list[dict[str, Any]]:
        """The store's log, oldest first (a line cut short by a kill is left out)."""
        try:
            lines = (self.root / LOG).read_text().splitlines()
        except FileNotFoundError:
            return []
        entries = []
        for line in lines:
            with suppress(ValueError):
                entries.append(json.loads(line))
        return entries

    def get(self, key: str) -> Path | None:
        """The folder of a complete entry, or None."""
        folder = self.root / key
        return folder if (folder / META).is_file() else None

    def put(self, key: str, meta: Mapping[str, Any], write: Callable[[Path], None]) -> Path:
        """Write an entry atomically: ``write(folder)`` fills a temporary folder first."""
        self.root.mkdir(parents=True, exist_ok=True)
        staging = self.root / f".staging-{key}-{uuid.uuid4().hex}"
        staging.mkdir()
        try:
            write(staging)
            meta = {**meta, FILES_DIGEST: files_digest(staging)}
            (staging / META).write_text(json.dumps(meta, indent=2, default=str))
            final = self.root / key
            try:
                os.rename(staging, final)
            except OSError:
                if self.get(key) is None:  # not a lost race with another writer: a real error
                    raise
        finally:
            if staging.exists():
                shutil.rmtree(staging, ignore_errors=True)
        return self.root / key

    def adopt(self, key: str, folder: Path, origin: str) -> Path:
        """Copy an entry made elsewhere (``origin`` names it) into the store under ``key``.

        Refused unless its ``meta.json`` names ``key`` and its files hash to the digest stored
        beside them: a model registered under one key must never be served for another.
        """
        try:
            meta = json.loads((Path(folder) / META).read_text())
        except (OSError, ValueError):
            raise StoreIntegrityError(
                f"{origin}: no readable {META}; not a stored generator"
            ) from None
        if meta.get("key") != key:
            raise StoreIntegrityError(
                f"{origin}: content key {meta.get('key')!r} does not match {key!r}; refused"
            )
        if meta.get(FILES_DIGEST) != files_digest(folder):
            raise StoreIntegrityError(
                f"{origin}: files do not match the digest stored with key {key!r}; refused"
            )
        entry = {k: v for k, v in meta.items() if k != FILES_DIGEST}

        def copy(staging: Path) -> None:
            skip_meta = shutil.ignore_patterns(META)  # put() writes it, with a fresh digest
            shutil.copytree(folder, staging, dirs_exist_ok=True, ignore=skip_meta)

        return self.put(key, entry, copy)

    def checkpoints(self, key: str) -> Path:
        """Where the training of entry ``key`` keeps its checkpoints until the entry is put."""
        folder = self.root / TRAINING / key
        folder.mkdir(parents=True, exist_ok=True)
        return folder

    @contextmanager
    def training_lock(self, key: str) -> Iterator[None]:
        """Held while entry ``key`` is made, so parallel jobs never make it twice.

        A second job asking for the same model waits, then finds it stored. (``filelock``:
        OS locks on every platform, released when the holder dies; on a cluster, give each
        node its own store or use a file system whose locks work across nodes.)
        """
        (self.root / TRAINING).mkdir(parents=True, exist_ok=True)
        lock = FileLock(self.root / TRAINING / f"{key}.lock", timeout=-1 if self.wait else 0)
        try:
            lock.acquire()
        except Timeout:
            raise StoreBusy(f"{self.root}: another job is making {key!r}") from None
        try:
            yield
        finally:
            lock.release()

    def finish_training(self, key: str) -> None:
        """Drop the checkpoints of ``key`` once its entry is stored."""
        shutil.rmtree(self.root / TRAINING / key, ignore_errors=True)

    def discard(self, key: str) -> None:
        """Remove an entry (e.g. one whose files turned out to be unreadable)."""
        shutil.rmtree(self.root / key, ignore_errors=True)

    def windows(self, key: str, make: Callable[[], np.ndarray]) -> np.ndarray:
        """Synthetic windows stored under ``key``, made (and stored atomically) if missing.

        Every classifier of a sweep trains on the same synthetic windows of a recording; they
        are generated once and read back by the other jobs. Arrays computed from them alone
        (the t-SNE embedding of a job's figure) are stored the same way, for the same reason.
        """
        path = self.root / "windows" / f"{key}.npy"
        stored = _load_windows(path)  # files appear whole (os.replace): no lock to read one
        if stored is not None:
            return stored
        with self.training_lock(f"windows-{key}"):  # parallel jobs make them once
            stored = _load_windows(path)  # made while this job waited
            if stored is not None:
                return stored
            path.unlink(missing_ok=True)  # torn or foreign file: make it again
            windows = make()
            path.parent.mkdir(parents=True, exist_ok=True)
            staging = path.with_name(f".{key}-{uuid.uuid4().hex}.npy")
            np.save(staging, windows, allow_pickle=False)
            os.replace(staging, path)
        return windows


def _load_windows(path: Path) -> np.ndarray | None:
    """The array stored at ``path``, or None if there is none or it cannot be read."""
    if not path.is_file():
        return None
    try:
        return np.load(path, allow_pickle=False)
    except (OSError, ValueError):
        return None
