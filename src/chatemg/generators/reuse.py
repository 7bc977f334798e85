"""Train a generator once per (data, intent, config, seed) and reload it everywhere else.

The benchmark calls :func:`fit_or_load` for every intent of every fold; the first job that
needs a model trains and stores it, every later job (other classifiers, other methods, a rerun
of the sweep) loads it. An entry that cannot be loaded (a corrupt or foreign file) is reported,
discarded and retrained rather than crashing the job.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from chatemg.generators.interface import IntentGenerator, TrainedGenerator
from chatemg.generators.store import GeneratorStore, chunks_digest, content_key
from chatemg.intents import Intent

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
) -> bool:
    """Fit ``generator`` or load its stored twin; True when it was loaded from the store."""
    if store is None or not isinstance(generator, TrainedGenerator):
        generator.fit(chunks, seed, logger)
        return False
    key = reuse_key(generator, chunks, intent, seed)
    folder = store.get(key)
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
    generator.fit(chunks, seed, logger)
    meta = {"key": key, "intent": intent.label, "seed": seed, "settings": generator.settings()}
    store.put(key, {**meta, **(provenance or {})}, generator.save)
    return False
