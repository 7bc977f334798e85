"""Train a generator once per (data, intent, config, seed) and reload it everywhere else.

The benchmark calls :func:`fit_or_load_model` for every model of every fold (one per intent,
or one intent-conditioned model for all: :class:`~chatemg.generators.IntentModel`); the first
job that needs a model trains and stores it, every later job (other classifiers, other methods,
a rerun of the sweep) loads it. An entry that cannot be loaded (a corrupt or foreign file) is
reported, discarded and retrained rather than crashing the job; a training that was killed
resumes from its last checkpoint (kept under the store's ``.training/<key>/``) when the job runs
again. A conditioned model is one entry, keyed by every intent's chunks; its ``meta.json`` lists
the intents it serves (``intents``), and :func:`load_generators` gives each its view.

Each model asked of the store leaves lines in its log (:meth:`GeneratorStore.note`): ``busy``
(another job holds its lock), ``loaded`` or ``fetched`` (with the seconds waited for the lock),
``training`` (whether a checkpoint was there to resume) and ``trained`` (steps, the step it
resumed from, seconds).

The store is a local cache: with a ``remote`` (the tracking server's model registry,
:class:`chatemg.zoo.registry.ModelRegistry`), a key missing locally is fetched from it
before anything trains, and a model trained here is published to it.
"""

from __future__ import annotations

import dataclasses
import json
import time
import warnings
from collections.abc import Mapping, Sequence
from contextlib import ExitStack
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from hydra.utils import instantiate

from chatemg.errors import ChatEMGError
from chatemg.generators import IntentGenerator, IntentModel, TrainedGenerator, intent_models
from chatemg.intents import INTENTS, Intent
from chatemg.zoo.store import META, GeneratorStore, StoreBusy, chunks_digest, content_key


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
    return model_key(IntentModel(generator, (intent,)), {intent: chunks}, seed)


def model_key(model: IntentModel, chunks: Mapping[Intent, Sequence[np.ndarray]], seed: int) -> str:
    """The content key of ``model`` fitted on its intents' ``chunks`` with ``seed``: an
    intent's own model keeps the key it always had; a shared one is keyed by each intent's
    chunks (which intent a chunk is of changes the model)."""
    generator = model.generator
    digests = {intent.label: chunks_digest(chunks[intent]) for intent in model.intents}
    identity = (
        {"intents": list(digests), "data": digests}
        if model.shared
        else {"intent": model.label, "data": digests[model.label]}
    )
    return content_key(
        {
            "format": STORE_FORMAT,
            "generator": f"{type(generator).__module__}.{type(generator).__qualname__}",
            "settings": generator.settings(),
            "seed": seed,
            **identity,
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
    """:func:`fit_or_load_model` for one intent's own generator; True when loaded."""
    model = IntentModel(generator, (intent,))
    return fit_or_load_model(model, {intent: chunks}, seed, store, provenance, logger, remote)


def fit_or_load_model(
    model: IntentModel,
    chunks: Mapping[Intent, Sequence[np.ndarray]],
    seed: int,
    store: GeneratorStore | None,
    provenance: Mapping[str, Any] | None = None,
    logger: Any = False,
    remote: RemoteModels | None = None,
) -> bool:
    """Fit ``model`` on its intents' ``chunks`` or load its stored twin (local, else
    ``remote``); True when loaded.

    A store that does not wait raises :class:`~chatemg.zoo.store.StoreBusy` (before
    any work) while another job holds the model's lock.
    """
    generator, training = model.generator, model.training_chunks(chunks)
    if store is None or not isinstance(generator, TrainedGenerator):
        generator.fit(training, seed, logger)
        return False
    if getattr(generator, "snapshot", None) is not None:
        return _snapshot_of_run(model, chunks, seed, store, provenance, logger, remote)
    key = model_key(model, chunks, seed)
    asked = time.perf_counter()
    with ExitStack() as held:
        try:  # a parallel job training the same model: wait for it
            held.enter_context(store.training_lock(key))
        except StoreBusy:
            store.note("busy", key)  # another job holds it: this one comes back for it later
            raise
        waited = round(time.perf_counter() - asked, 3)
        folder, origin = store.get(key), "loaded"
        if folder is None and remote is not None:
            folder, origin = remote.fetch(key, store), "fetched"
        if folder is not None:
            try:
                generator.load(folder)
                store.note(origin, key, waited_s=waited)
                return True
            except Exception as exc:  # any unreadable entry is retrained, never trusted
                warnings.warn(
                    f"{folder}: stored generator unreadable ({type(exc).__name__}: {exc});"
                    " retraining it",
                    RuntimeWarning,
                    stacklevel=2,
                )
                store.discard(key)
        checkpoints = store.checkpoints(key)
        resumable = (checkpoints / "last.ckpt").is_file()  # left by an interrupted training
        store.note("training", key, waited_s=waited, checkpoint=resumable)
        started = time.perf_counter()
        generator.fit(training, seed, logger, checkpoint_dir=checkpoints)
        meta = {**_entry_meta(model, key, seed), **(provenance or {})}
        folder = store.put(key, meta, generator.save)
        store.finish_training(key)
        result = generator.training_result()
        store.note(
            "trained", key, seconds=round(time.perf_counter() - started, 3),
            steps=result.steps if result else None,
            resumed_from_step=result.resumed_from_step if result else None,
        )  # fmt: skip
        if remote is not None:
            remote.publish(key, folder, generator)
    return False


def _snapshot_of_run(
    model: IntentModel,
    chunks: Mapping[Intent, Sequence[np.ndarray]],
    seed: int,
    store: GeneratorStore,
    provenance: Mapping[str, Any] | None,
    logger: Any,
    remote: RemoteModels | None,
) -> bool:
    """A snapshot (a step of one training run, the generator's ``snapshot``) is stored as a
    model of its own under its key, so its windows and its reuse work as any model's. Absent,
    it is taken from the run's entry, the run trained first where it is not stored: every
    snapshot of a run shares that one training. True when the run was loaded, not trained."""
    generator = model.generator
    key = model_key(model, chunks, seed)
    with store.training_lock(key):
        folder = store.get(key)
        if folder is not None:
            generator.load(folder)
            return True
        run = dataclasses.replace(model, generator=dataclasses.replace(generator, snapshot=None))
        reused = fit_or_load_model(run, chunks, seed, store, provenance, logger, remote)
        generator.load(store.get(model_key(run, chunks, seed)))
        meta = {**_entry_meta(model, key, seed), **(provenance or {})}
        store.put(key, meta, generator.save)
    return reused


def _entry_meta(model: IntentModel, key: str, seed: int) -> dict[str, Any]:
    """What an entry's ``meta.json`` says of its model; ``intents`` only for a shared one."""
    meta = {"key": key, "intent": model.label, "seed": seed, "settings": model.generator.settings()}
    return meta | ({"intents": [i.label for i in model.intents]} if model.shared else {})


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


def served_intents(folder: Path) -> tuple[Intent, ...]:
    """The intents a store entry's model generates (its ``meta.json``'s ``intents``, else its
    one ``intent``)."""
    meta = json.loads((folder / META).read_text())
    by_label = {intent.label: intent for intent in INTENTS}
    return tuple(by_label[label] for label in meta.get("intents") or [meta["intent"]])


def load_views(folder: Path) -> dict[Intent, IntentGenerator]:
    """Each served intent's generator from a store entry: the stored generator itself, or
    the views of a conditioned model."""
    generator = load_entry(folder)
    (model,) = intent_models(lambda: generator, served_intents(folder))
    return model.views()


def load_generators(folders: Mapping[Intent, Path]) -> dict[Intent, IntentGenerator]:
    """The generator of each intent from the entry named for it, each entry loaded once (a
    conditioned model named for every intent gives each its view)."""
    loaded: dict[Path, dict[Intent, IntentGenerator]] = {}
    generators = {}
    for intent, folder in folders.items():
        if folder not in loaded:
            loaded[folder] = load_views(folder)
        if intent not in loaded[folder]:
            served = ", ".join(i.label for i in loaded[folder])
            raise GeneratorStoreError(f"{folder}: generates {served}, not {intent.label}")
        generators[intent] = loaded[folder][intent]
    return generators
