"""Where trained generators live: the content-addressed store, reuse, the MLflow registry.

``generators/`` makes and scores models; this package keeps them. A model is stored once under
a key of its training data, config and seed (:mod:`~chatemg.zoo.store`), fitted or loaded
through that key (:mod:`~chatemg.zoo.reuse`), mirrored to the tracking server's model registry
(:mod:`~chatemg.zoo.registry`) and listed with its held-out scores (:mod:`~chatemg.zoo.catalog`).
"""

from chatemg.zoo.catalog import SCORES, GeneratorVersion, crown, registered_generators
from chatemg.zoo.registry import KEY_TAG, ModelRegistry, complete_prompts, entry_meta, fetch_model
from chatemg.zoo.reuse import (
    RemoteModels,
    fit_or_load,
    fit_or_load_model,
    load_entry,
    load_generators,
    load_views,
    model_key,
    reuse_key,
    served_intents,
)
from chatemg.zoo.store import (
    TRAINING,
    GeneratorStore,
    StoreBusy,
    StoreIntegrityError,
    chunks_digest,
    content_key,
)

__all__ = [
    "KEY_TAG",
    "SCORES",
    "TRAINING",
    "GeneratorStore",
    "GeneratorVersion",
    "ModelRegistry",
    "RemoteModels",
    "StoreBusy",
    "StoreIntegrityError",
    "chunks_digest",
    "complete_prompts",
    "content_key",
    "crown",
    "entry_meta",
    "fetch_model",
    "fit_or_load",
    "fit_or_load_model",
    "load_entry",
    "load_generators",
    "load_views",
    "model_key",
    "registered_generators",
    "reuse_key",
    "served_intents",
]
