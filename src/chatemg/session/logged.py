"""A classifier bundle as an MLflow model, so ``chatemg-infer models:/...`` works anywhere.

The bundle folder (classifier, window length, label map, preprocessing recipe, decision rule
of the stream replay) is the model's data; the model predicts intents of windows
``(N, window_length, 8)``. It is logged by the ``chatemg-adapt`` run that trained it and
registered (default name ``chatemg-bundle-<dataset>-<subject>-<classifier>``: one model per
patient and classifier, a version per adaptation), so the clinic laptop that drives the
orthosis needs only the server's address and the model's name. Its input example is a few
windows of a simulated recording: the patient's own windows must not travel with the model.
"""

from __future__ import annotations

import re
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
from mlflow.entities.model_registry import ModelVersion
from mlflow.models import ModelSignature
from mlflow.types import Schema, TensorSpec

from chatemg.data.simulated import example_windows
from chatemg.mlflow_models import download_model_folder, log_folder_model
from chatemg.recording import N_CHANNELS
from chatemg.session.bundle import Bundle

DATA_NAME = "bundle"
EXAMPLE_WINDOWS = 3
MODEL_SCHEMES = ("models:/",)


class BundleModel:
    """The pyfunc face of a bundle: windows in, intent codes out."""

    def __init__(self, bundle: Bundle) -> None:
        self.bundle = bundle

    def predict(self, model_input: np.ndarray, params: dict | None = None) -> np.ndarray:
        return np.asarray(self.bundle.predict(np.asarray(model_input)), dtype=np.int64)


def _load_pyfunc(data_path: str) -> BundleModel:
    """pyfunc's loader hook (``loader_module``): the model's data folder is a bundle."""
    return BundleModel(Bundle.load(Path(data_path)))


def bundle_name(dataset: str, subject: str, classifier: str) -> str:
    """The default registered name of a patient's bundle."""
    name = "-".join(["chatemg-bundle", dataset, subject, classifier])
    return re.sub(r"[^A-Za-z0-9_.-]+", "-", name).strip("-")


def log_bundle(
    uri: str, run_id: str, folder: Path, bundle: Bundle, register_as: str
) -> ModelVersion:
    """Log the saved bundle ``folder`` as a model of ``run_id``, registered as ``register_as``."""
    windows = TensorSpec(np.dtype(np.int64), (-1, bundle.window_length, N_CHANNELS))
    intents = TensorSpec(np.dtype(np.int64), (-1,))
    tags = {
        "recording": str(bundle.summary.get("recording")),
        "subject": str(bundle.summary.get("subject")),
        "classifier": bundle.classifier_name,
        "window_length": str(bundle.window_length),
    }
    return log_folder_model(
        uri, run_id, folder,
        data_name=DATA_NAME, loader_module=__name__,
        signature=ModelSignature(Schema([windows]), Schema([intents])),
        input_example=example_windows(EXAMPLE_WINDOWS, bundle.window_length),
        register_as=register_as, tags=tags,
        metadata={**tags, "labels": {str(k): v for k, v in bundle.labels.items()}},
        description="Intent classifier adapted with chatemg-adapt; chatemg-infer replays a"
        " recording through it.",
    )  # fmt: skip


def is_model_uri(text: str) -> bool:
    return text.startswith(MODEL_SCHEMES)


@contextmanager
def bundle_folder(uri: str, location: str) -> Iterator[Path]:
    """A bundle folder: ``location`` itself, or a model URI's bundle downloaded for the block."""
    if not is_model_uri(location):
        yield Path(location)
        return
    with tempfile.TemporaryDirectory() as tmp:
        yield download_model_folder(uri, location, DATA_NAME, Path(tmp))
