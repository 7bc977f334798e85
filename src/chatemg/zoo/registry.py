"""Trained generators as MLflow models: logged by the run that trained them, registered, fetched.

A lab trains where the compute is and adapts where the patient is; the local
:class:`~chatemg.zoo.store.GeneratorStore` is a cache in front of the tracking server.
Every generator a benchmark job trains is logged as a ``pyfunc`` model of that job's run (the
store entry as its data: weights, config, data-pool provenance, validation curve) and
registered as a new version of the model of its role.

One registered model per role, its versions the candidates for it. A role is what a clinic
asks the registry for: the generator of one intent for one dataset's patients,
``chatemg-generator-<dataset>-<intent>`` (a conditioned model serves every intent:
``...-relax-open-close``). Pool, generator kind, seed and training steps are the version's
tags, with the store's content key; so ``@champion`` (``chatemg-models champion``) is an alias
among the versions of one model and ``models:/chatemg-generator-<dataset>-open@champion``
always names the best known generator of that role. The dataset is in the name, not a tag: a
generator of one dataset's envelopes does not fit another's patients, and an alias is unique
only within one model, so one champion per (dataset, intent) takes one model per (dataset,
intent). The generator kind is a tag, not in the name: the champion is chosen across kinds.

A key missing locally is looked up by its content-key tag among the versions of every model,
downloaded (through the server's artifact proxy when it has one) and checked against the key
before the store adopts it.

As a model, a generator takes prompts ``(N, P, 8)`` of envelope integers and returns windows
``(N, length, 8)`` whose first ``P`` steps are the prompts; ``length``, ``seed`` and the
sampling settings are the model's parameters. A conditioned model also takes ``intent``, the
label of the intent to generate. The input example is a few prompts of a simulated recording
where the model's intent is cued.
"""

from __future__ import annotations

import json
import re
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from mlflow.exceptions import MlflowException
from mlflow.models import ModelSignature
from mlflow.tracking import MlflowClient
from mlflow.types import ParamSchema, ParamSpec, Schema, TensorSpec

from chatemg.data.simulated import example_windows
from chatemg.generators import IntentGenerator
from chatemg.intents import Intent
from chatemg.mlflow_models import (
    MODEL_URI,
    ModelURIError,
    download_model_folder,
    log_folder_model,
    resolve_version,
)
from chatemg.paper import WINDOW_LENGTH
from chatemg.recording import N_CHANNELS
from chatemg.zoo.reuse import load_views, served_intents
from chatemg.zoo.store import META, GeneratorStore

DATA_NAME = "generator"  # the store entry inside the model: data/generator
KEY_TAG = "content_key"
DEFAULT_LENGTH = WINDOW_LENGTH  # a generator that knows no context of its own: the paper's
INTENT_PARAM = "intent"  # which intent a conditioned model generates
EXAMPLE_PROMPTS, EXAMPLE_PROMPT_LENGTH = 3, 32  # the input example: (3, 32, 8)


def registered_name(dataset: str, intent: str) -> str:
    """The model of a role: ``chatemg-generator-<dataset>-<intent>``, in the characters MLflow
    UIs keep."""
    name = "-".join(["chatemg-generator", dataset, intent])
    return re.sub(r"[^A-Za-z0-9_.-]+", "-", name).strip("-")


class GeneratorModel:
    """The pyfunc face of a stored generator (see module doc): what ``_load_pyfunc`` gives.

    ``generators`` are the entry's, by intent: one, or a conditioned model's views, of which
    the ``intent`` parameter picks one.
    """

    def __init__(self, generators: Mapping[Intent, IntentGenerator]) -> None:
        self.generators = {intent.label: g for intent, g in generators.items()}

    def predict(self, model_input: np.ndarray, params: dict[str, Any] | None = None) -> np.ndarray:
        params = dict(params or {})
        generator = self.generator(params.pop(INTENT_PARAM, ""))
        return complete_prompts(generator, np.asarray(model_input), **params)

    def generator(self, label: str) -> IntentGenerator:
        """The generator of intent ``label``; an entry of one intent needs none named."""
        if not label and len(self.generators) == 1:
            return next(iter(self.generators.values()))
        if label not in self.generators:
            raise ValueError(
                f"{INTENT_PARAM} must be one of {', '.join(self.generators)}, got {label!r}"
            )
        return self.generators[label]


def _load_pyfunc(data_path: str) -> GeneratorModel:
    """pyfunc's loader hook (``loader_module``): the model's data folder is a store entry."""
    return GeneratorModel(load_views(Path(data_path)))


def complete_prompts(
    generator: IntentGenerator,
    prompts: np.ndarray,
    length: int = DEFAULT_LENGTH,
    seed: int = 0,
    **sampling: Any,
) -> np.ndarray:
    """Prompts ``(N, P, 8)`` completed to ``(N, length, 8)`` int64 windows.

    ``sampling`` overrides the generator's sampling settings (temperature, top_k) for this
    call; unknown names are refused rather than silently ignored.
    """
    saved = generator.sampling_settings()
    unknown = sorted(set(sampling) - set(saved))
    if unknown:
        raise ValueError(f"unknown sampling parameter(s) {unknown}; known: {sorted(saved)}")
    if prompts.ndim != 3 or prompts.shape[2] != N_CHANNELS or not 0 < prompts.shape[1] < length:
        raise ValueError(
            f"prompts must be (N, 0 < P < length={length}, {N_CHANNELS}), got {prompts.shape}"
        )
    windows = np.zeros((len(prompts), int(length), N_CHANNELS), dtype=np.int64)
    windows[:, : prompts.shape[1]] = prompts
    try:
        for name, value in sampling.items():
            setattr(generator, name, value)
        return generator.complete(windows, prompts.shape[1], int(seed)).astype(np.int64)
    finally:
        for name, value in saved.items():
            setattr(generator, name, value)


def signature(generator: IntentGenerator, intents: Sequence[str] = ()) -> ModelSignature:
    """Prompts in, windows out (both int64 ``(N, *, 8)``); length (by default the generator's
    context, else ``DEFAULT_LENGTH``), seed, sampling as params, and the intent for a model
    that serves several ``intents``."""
    tensor = TensorSpec(np.dtype(np.int64), (-1, -1, N_CHANNELS))
    length = generator.context_length() or DEFAULT_LENGTH
    params = [ParamSpec("length", "long", length), ParamSpec("seed", "long", 0)]
    if len(intents) > 1:
        params.append(ParamSpec(INTENT_PARAM, "string", ""))  # no default: one must be named
    for name, value in generator.sampling_settings().items():
        if isinstance(value, bool) or value is None:
            continue  # no typed default to declare (e.g. top_k=None: no truncation)
        kind = "long" if isinstance(value, int) else "double"
        params.append(ParamSpec(name, "string" if isinstance(value, str) else kind, value))
    return ModelSignature(Schema([tensor]), Schema([tensor]), ParamSchema(params))


@dataclass
class ModelRegistry:
    """The tracking server's registry as the store's remote (``reuse.RemoteModels``).

    ``run_id`` is the run that logs what it trains (None: fetch only); ``dataset`` names the
    registered models (with each entry's intent), ``generator`` is tagged on their versions
    with the pool each entry's provenance gives.
    """

    uri: str
    run_id: str | None = None
    dataset: str = "unknown"
    generator: str = "generator"

    def publish(self, key: str, folder: Path, generator: IntentGenerator) -> None:
        if self.run_id is None:
            return
        meta = entry_meta(folder)
        pool = "-".join(str(meta[k]) for k in ("scenario", "fold") if meta.get(k))
        intent = meta["intent"]
        result = getattr(generator, "result", None)
        tags = {
            KEY_TAG: key,
            "intent": intent,
            "dataset": self.dataset,
            "pool": pool,
            "generator": self.generator,
            "seed": str(meta.get("seed")),
            "recordings": str(len(meta.get("recordings", []))),
        }
        if result is not None:
            tags |= {"steps": str(result.steps), "best_val_loss": str(result.best_val_loss)}
        log_folder_model(
            self.uri, self.run_id, folder,
            data_name=DATA_NAME, loader_module=__name__,
            signature=signature(generator, meta.get("intents", ())),
            input_example=input_example(folder),
            register_as=registered_name(self.dataset, intent),
            tags=tags, metadata={**tags, "val_losses": list(getattr(result, "val_losses", ()))},
            description=f"ChatEMG-protocol generators of intent {intent} for {self.dataset};"
            " a version per trained generator (pool, generator and seed in its tags).",
        )  # fmt: skip

    def fetch(self, key: str, store: GeneratorStore) -> Path | None:
        client = MlflowClient(tracking_uri=self.uri)
        try:
            versions = client.search_model_versions(f"tags.{KEY_TAG} = '{key}'")
        except MlflowException:
            return None  # a store without a registry: nothing to fetch
        if not versions:
            return None
        newest = max(versions, key=lambda v: int(v.version))
        return fetch_model(self.uri, f"models:/{newest.name}/{newest.version}", store, key)


def input_example(folder: Path) -> np.ndarray | tuple[np.ndarray, dict[str, str]]:
    """A few simulated prompts where the entry's (first) intent is cued; a conditioned model's
    example names that intent (its ``intent`` parameter has no default)."""
    intents = served_intents(folder)
    prompts = example_windows(EXAMPLE_PROMPTS, EXAMPLE_PROMPT_LENGTH, intents[:1])
    return prompts if len(intents) == 1 else (prompts, {INTENT_PARAM: intents[0].label})


def entry_meta(folder: Path) -> dict[str, Any]:
    """A store entry's ``meta.json``: key, intent (and a shared model's intents), seed,
    settings, config, provenance."""
    return json.loads((folder / META).read_text())


def fetch_model(uri: str, model_uri: str, store: GeneratorStore, key: str | None = None) -> Path:
    """Generator ``model_uri`` (``models:/NAME/VERSION`` or ``models:/NAME@ALIAS``) in
    ``store``, downloaded unless cached; its entry folder there.

    The key is the registered version's tag (``key``, when the caller looked it up); the
    store adopts the download only if its content matches that key.
    """
    if MODEL_URI.fullmatch(model_uri) is None:
        raise ModelURIError(f"{model_uri}: expected models:/NAME/VERSION or models:/NAME@ALIAS")
    expected = key or resolve_version(uri, model_uri).tags.get(KEY_TAG)
    if not expected:
        raise ModelURIError(f"{model_uri}: not a chatemg generator (no {KEY_TAG} tag)")
    cached = store.get(expected)
    if cached is not None:
        return cached
    with tempfile.TemporaryDirectory() as tmp:
        folder = download_model_folder(uri, model_uri, DATA_NAME, Path(tmp))
        return store.adopt(expected, folder, model_uri)
