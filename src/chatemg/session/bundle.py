"""A classifier bundle: everything a device needs to turn an envelope stream into intents.

A bundle is one folder: ``classifier.skops`` (the trained classifier, written by skops, no
pickle), for the transformer ``network.npz`` (its weights as plain arrays), and ``bundle.json``
(what was trained on what: the window length, the label map, the preprocessing recipe the
envelope must follow, the causal recipe a stream goes through (:meth:`Bundle.stream_recipe`),
the controller between the classifier and the hand (:mod:`chatemg.session.controller`:
confidence rejection, a majority vote), the generators' provenance, the adaptation's timings,
and the SHA-256 of every classifier file). A bundle written on one machine loads in a fresh
process on another one with the same chatemg installed and predicts the same intents.

Loading runs no code from the folder: each classifier file must match the SHA-256 that
``bundle.json`` records (an altered or truncated file is refused), ``classifier.skops`` may hold
only classes defined in :data:`TRUSTED_PACKAGE` (and :data:`TRUSTED_TYPES`) besides skops'
own trusted ones (any other type is refused before anything is built), and the weights load
with ``allow_pickle=False``. Format 1 bundles (a pickled ``classifier.pkl``) are refused with a
line saying to re-run ``chatemg-adapt``. ``chatemg-export`` turns a bundle into what a
controller loads (JSON, C,
ONNX; :mod:`chatemg.session.export`).
"""

from __future__ import annotations

import copy
import hashlib
import importlib
import json
import os
import shutil
import tempfile
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import skops.io as sio

from chatemg.classifiers import IntentClassifier, TransformerClassifier
from chatemg.data.causal import MYO_ENVELOPE, StreamRecipe
from chatemg.errors import ChatEMGError
from chatemg.intents import INTENTS
from chatemg.recording import N_CHANNELS
from chatemg.session.controller import DIRECT, Controller

FORMAT = 2
MODEL_FILE = "classifier.skops"
NETWORK_FILE = "network.npz"
META_FILE = "bundle.json"
OLD_MODEL_FILE = "classifier.pkl"  # format 1, refused
LABELS = {int(i): i.label for i in INTENTS}
#: The package whose own classes ``classifier.skops`` may hold beyond skops' defaults (numpy,
#: scikit-learn's estimators, builtins): the benchmark's classifiers and what they are made of
#: (a classifier added there is trusted without a list to update).
TRUSTED_PACKAGE = "chatemg.classifiers"
#: Other types trusted by name: what scikit-learn's trees are made of.
TRUSTED_TYPES = frozenset({"sklearn.tree._tree.Tree"})
RERUN = "re-run chatemg-adapt to write a new bundle"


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
    controller: Controller = DIRECT

    def predict(self, windows: np.ndarray) -> np.ndarray:
        """Intents of windows ``(N, window_length, 8)``."""
        return self.classifier.predict(self._windows(windows))

    def predict_proba(self, windows: np.ndarray) -> np.ndarray:
        """Probabilities ``(N, 3)`` of windows ``(N, window_length, 8)``, columns in intent
        order (relax, open, close); :meth:`predict` is their argmax, the controller's confidence
        rejection reads their largest."""
        return self.classifier.predict_proba(self._windows(windows))

    def _windows(self, windows: np.ndarray) -> np.ndarray:
        windows = np.asarray(windows)
        if windows.ndim != 3 or windows.shape[1:] != (self.window_length, N_CHANNELS):
            raise BundleError(
                f"the bundle takes windows of {self.window_length} steps x {N_CHANNELS}"
                f" channels, got {windows.shape[1:]}"
            )
        return windows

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
            files = _write_classifier(self.classifier, staging)
            meta = {"format": FORMAT, **asdict(self), "files": files}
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
        if not (folder / META_FILE).is_file():
            raise BundleError(f"{folder}: not a chatemg bundle (no {META_FILE})")
        try:
            meta = json.loads((folder / META_FILE).read_text())
        except (OSError, ValueError) as exc:
            problem = f"{type(exc).__name__}: {exc}"
            raise BundleError(f"{folder}: unreadable bundle ({problem})") from None
        version = meta.get("format") if isinstance(meta, dict) else None
        if version == 1:
            raise BundleError(
                f"{folder}: bundle format 1 keeps a pickled {OLD_MODEL_FILE}, which chatemg no"
                f" longer loads (unpickling can run code); {RERUN}"
            )
        if version != FORMAT:
            raise BundleError(f"{folder}: bundle format {version}, expected {FORMAT}")
        return Bundle(
            classifier=_read_classifier(folder, meta.get("files")),
            classifier_name=meta["classifier_name"],
            window_length=int(meta["window_length"]),
            preprocessing=meta["preprocessing"],
            generators=meta["generators"],
            summary=meta["summary"],
            labels={int(k): v for k, v in meta["labels"].items()},
            controller=_controller(folder, meta.get("controller")),
        )


def _controller(folder: Path, params: Any) -> Controller:
    """The bundle's controller options (the defaults for a bundle written before them)."""
    try:
        return Controller.from_params(params)
    except (TypeError, ValueError, AttributeError) as exc:
        raise BundleError(f"{folder}: {META_FILE} has a bad controller ({exc})") from None


def sha256(path: Path) -> str:
    """The hex SHA-256 of a file's bytes."""
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _own_class(name: str) -> bool:
    """Whether ``name`` (``module.Class``) is a class defined in :data:`TRUSTED_PACKAGE`."""
    module, _, attribute = name.rpartition(".")
    if not (module == TRUSTED_PACKAGE or module.startswith(TRUSTED_PACKAGE + ".")):
        return False
    try:
        found = getattr(importlib.import_module(module), attribute)
    except (ImportError, AttributeError):
        return False
    return isinstance(found, type) and found.__module__ == module


def _write_classifier(classifier: IntentClassifier, folder: Path) -> dict[str, str]:
    """``classifier.skops`` (and a transformer's ``network.npz``); their SHA-256 by name."""
    names = [MODEL_FILE]
    if isinstance(classifier, TransformerClassifier):
        np.savez(folder / NETWORK_FILE, **classifier.network_arrays())
        names.append(NETWORK_FILE)
        classifier = copy.copy(classifier)  # the weights travel as arrays, not as torch objects
        classifier.network_ = None
        classifier._pretrained_state = None  # a bundle predicts; it is not adapted again
    sio.dump(classifier, folder / MODEL_FILE)
    return {name: sha256(folder / name) for name in names}


def _read_classifier(folder: Path, files: Any) -> IntentClassifier:
    """The classifier of a bundle folder, once its files match their recorded SHA-256."""
    if not isinstance(files, dict) or MODEL_FILE not in files:
        raise BundleError(f"{folder}: {META_FILE} records no SHA-256 of {MODEL_FILE}; {RERUN}")
    for name, digest in files.items():
        if name not in (MODEL_FILE, NETWORK_FILE):
            raise BundleError(f"{folder}: {META_FILE} names an unknown classifier file {name!r}")
        if not (folder / name).is_file():
            raise BundleError(f"{folder}: not a complete chatemg bundle (no {name})")
        if sha256(folder / name) != digest:
            raise BundleError(
                f"{folder}: {name} does not match the SHA-256 {META_FILE} records (altered or"
                f" corrupted); refusing to load it, {RERUN}"
            )
    path = folder / MODEL_FILE
    try:
        untrusted = set(sio.get_untrusted_types(file=path))
        refused = sorted(t for t in untrusted if t not in TRUSTED_TYPES and not _own_class(t))
        if refused:
            raise BundleError(
                f"{folder}: {MODEL_FILE} holds types chatemg does not trust"
                f" ({', '.join(refused)}); refusing to load it"
            )
        classifier = sio.load(path, trusted=sorted(untrusted))
        if not isinstance(classifier, IntentClassifier):
            raise BundleError(f"{folder}: {MODEL_FILE} holds no intent classifier")
        if isinstance(classifier, TransformerClassifier):
            with np.load(folder / NETWORK_FILE, allow_pickle=False) as arrays:
                classifier.load_network_arrays(dict(arrays))
    except BundleError:
        raise
    except Exception as exc:  # a damaged archive fails in many ways; each is one line
        raise BundleError(
            f"{folder}: unreadable bundle ({type(exc).__name__}: {exc})".splitlines()[0]
        ) from None
    return classifier
