"""Train a generator once per (data, intent, config, seed) and reload it everywhere else.

The benchmark calls :func:`fit_or_load` for every intent of every fold; the first job that
needs a model trains and stores it, every later job (other classifiers, other methods, a rerun
of the sweep) loads it. An entry that cannot be loaded (a corrupt or foreign file) is reported,
discarded and retrained rather than crashing the job; a training that was killed resumes from
its last checkpoint (kept under the store's ``.training/<key>/``) when the job runs again.

The store is a local cache: with a ``remote`` (the tracking server's model registry,
:class:`chatemg.zoo.registry.ModelRegistry`), a key missing locally is fetched from it
before anything trains, and a model trained here is published to it.
"""

from __future__ import annotations

import json
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from hydra.utils import instantiate

from chatemg.errors import ChatEMGError
from chatemg.generators import IntentGenerator, TrainedGenerator
from chatemg.intents import Intent
from chatemg.zoo.store import META, GeneratorStore, chunks_digest, content_key


class GeneratorStoreError(ChatEMGError):
    """A stored generator that cannot be found or rebuilt (named by its folder)."""


class RemoteModels(Protocol):
    """Where trained generators live beyond the local store (see module doc)."""

    def fetch(self, key: str, store: GeneratorStore) -> Path | None:
        """Copy the model stored under ``key`` into ``store``; its folder, or None if unknown."""

    def publish(self, key: str, folder: Path, generator: IntentGenerator) -> None:
        """Make the model just stored in ``folder`` (under ``key``) available to others."""


#: Bumped when the stored files' format changes, so old entries are not misread.
STORE_FORMAT = 1


def reuse_key(
    generator: TrainedGenerator, chunks: Sequence[np.ndarray], intent: Intent, seed: int
) -> str:
    """The content key of the model that ``generator.fit(chunks, seed)`` would produce."""
    return content_key(
        {
            "format": STORE_FORMAT,
            "generator": f"{type(generator).__module__}.{type(generator).__qualname__}",
            "settings": generator.settings(),
            "intent": intent.label,
            "seed": seed,
            "data": chunks_digest(chunks),
        }
    )


def fit_or_load(
    generator: IntentGenerator,
    chunks: Sequence[np.ndarray],
    intent: Intent,
    seed: int,
    store: GeneratorStore | None,
    provenance: Mapping[str, Any] | None = None,
    logger: Any = False,
    remote: RemoteModels | None = None,
) -> bool:
    """Fit ``generator`` or load its stored twin (local, else ``remote``); True when loaded.

    A store that does not wait raises :class:`~chatemg.zoo.store.StoreBusy` (before
    any work) while another job holds the model's lock.
    """
    if store is None or not isinstance(generator, TrainedGenerator):
        generator.fit(chunks, seed, logger)
        return False
    key = reuse_key(generator, chunks, intent, seed)
    with store.training_lock(key):  # a parallel job training the same model: wait for it
        folder = store.get(key)
        if folder is None and remote is not None:
            folder = remote.fetch(key, store)
        if folder is not None:
            try:
                generator.load(folder)
                return True
            except Exception as exc:  # any unreadable entry is retrained, never trusted
                warnings.warn(
                    f"{folder}: stored generator unreadable ({type(exc).__name__}: {exc});"
                    " retraining it",
                    RuntimeWarning,
                    stacklevel=2,
                )
                store.discard(key)
        generator.fit(chunks, seed, logger, checkpoint_dir=store.checkpoints(key))
        meta = {"key": key, "intent": intent.label, "seed": seed, "settings": generator.settings()}
        folder = store.put(key, {**meta, **(provenance or {})}, generator.save)
        store.finish_training(key)
        if remote is not None:
            remote.publish(key, folder, generator)
    return False


def load_stored(store: GeneratorStore, key: str) -> IntentGenerator:
    """The generator stored under ``key``, rebuilt from the config kept beside its weights."""
    folder = store.get(key)
    if folder is None:
        raise GeneratorStoreError(f"{store.root}: no stored generator {key!r}")
    return load_entry(folder)


def load_entry(folder: Path) -> IntentGenerator:
    """The generator of a store entry's folder, rebuilt from the config in its ``meta.json``."""
    meta = json.loads((folder / META).read_text())
    config = meta.get("config")
    if not config:
        raise GeneratorStoreError(
            f"{folder}: stored without its config (an older chatemg made it); rerun the"
            " benchmark job that trained it to store it again"
        )
    generator = instantiate(config)
    try:
        generator.load(folder)
    except Exception as exc:
        raise GeneratorStoreError(f"{folder}: unreadable ({type(exc).__name__}: {exc})") from None
    return generator
