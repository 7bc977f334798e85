"""A classifier bundle: everything a device needs to turn an envelope stream into intents.

A bundle is one folder: ``classifier.pkl`` (the trained classifier object) and
``bundle.json`` (what was trained on what: the window length, the label map, the
preprocessing recipe the envelope must follow, the causal recipe a stream goes through
(:meth:`Bundle.stream_recipe`), the generators' provenance, the adaptation's timings). A
bundle written on one machine loads in a fresh process on another one with the same chatemg
installed and predicts the same intents. ``classifier.pkl`` is a pickle: load
bundles you made or trust, as with any pickled model.
"""

from __future__ import annotations

import json
import os
import pickle
import shutil
import tempfile
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from chatemg.classifiers import IntentClassifier
from chatemg.data.causal import MYO_ENVELOPE, StreamRecipe
from chatemg.errors import ChatEMGError
from chatemg.intents import INTENTS
from chatemg.recording import N_CHANNELS

FORMAT = 1
MODEL_FILE = "classifier.pkl"
META_FILE = "bundle.json"
LABELS = {int(i): i.label for i in INTENTS}


class BundleError(ChatEMGError):
    """A bundle folder that cannot be read, or input a bundle cannot be applied to."""


@dataclass
class Bundle:
    """A trained intent classifier with what it needs to be used (see module doc)."""

    classifier: IntentClassifier
    classifier_name: str
    window_length: int
    preprocessing: dict[str, Any]
    generators: dict[str, Any] = field(default_factory=dict)
    summary: dict[str, Any] = field(default_factory=dict)
    labels: dict[int, str] = field(default_factory=lambda: dict(LABELS))

    def predict(self, windows: np.ndarray) -> np.ndarray:
        """Intents of windows ``(N, window_length, 8)``."""
        windows = np.asarray(windows)
        if windows.ndim != 3 or windows.shape[1:] != (self.window_length, N_CHANNELS):
            raise BundleError(
                f"the bundle takes windows of {self.window_length} steps x {N_CHANNELS}"
                f" channels, got {windows.shape[1:]}"
            )
        return self.classifier.predict(windows)

    def stream_recipe(self, raw: bool = False) -> StreamRecipe:
        """The causal preprocessing a stream of this bundle goes through (``chatemg.data.causal``):
        ``preprocessing["stream"]`` when the bundle records it, else the causal counterpart of
        its recorded median filter (kernel 9 when it records none). ``raw=True``: the stream
        carries raw Myo samples, converted by the bundle's recorded envelope recipe (the
        readers' default when it records none) with the running DC."""
        recorded = self.preprocessing.get("stream")
        if recorded:
            recipe = StreamRecipe.from_params(recorded)
        else:
            kernel = self.preprocessing.get("median_filter", {}).get("kernel", 9)
            recipe = StreamRecipe(median_kernel=int(kernel))
        if raw:
            envelope = recipe.envelope or self.preprocessing.get("envelope")
            return StreamRecipe("raw", recipe.median_kernel, envelope or MYO_ENVELOPE)
        return recipe

    def save(self, folder: Path) -> Path:
        """Write the bundle to ``folder`` (built beside it, then renamed into place)."""
        folder = Path(folder)
        folder.parent.mkdir(parents=True, exist_ok=True)
        staging = Path(tempfile.mkdtemp(prefix=f".{folder.name}.", dir=folder.parent))
        try:
            with open(staging / MODEL_FILE, "wb") as handle:
                pickle.dump(self.classifier, handle, protocol=pickle.HIGHEST_PROTOCOL)
            meta = {"format": FORMAT, **asdict(self)}
            del meta["classifier"]
            (staging / META_FILE).write_text(json.dumps(meta, indent=2, default=str))
            if folder.exists():
                shutil.rmtree(folder)
            os.rename(staging, folder)
        finally:
            shutil.rmtree(staging, ignore_errors=True)
        return folder

    @staticmethod
    def load(folder: Path) -> Bundle:
        folder = Path(folder)
        if not (folder / META_FILE).is_file() or not (folder / MODEL_FILE).is_file():
            raise BundleError(f"{folder}: not a chatemg bundle (no {META_FILE} / {MODEL_FILE})")
        try:
            meta = json.loads((folder / META_FILE).read_text())
            with open(folder / MODEL_FILE, "rb") as handle:
                classifier = pickle.load(handle)
        except (OSError, ValueError, pickle.UnpicklingError, EOFError) as exc:
            problem = f"{type(exc).__name__}: {exc}"
            raise BundleError(f"{folder}: unreadable bundle ({problem})") from None
        if meta.get("format") != FORMAT:
            raise BundleError(f"{folder}: bundle format {meta.get('format')}, expected {FORMAT}")
        return Bundle(
            classifier=classifier,
            classifier_name=meta["classifier_name"],
            window_length=int(meta["window_length"]),
            preprocessing=meta["preprocessing"],
            generators=meta["generators"],
            summary=meta["summary"],
            labels={int(k): v for k, v in meta["labels"].items()},
        )
