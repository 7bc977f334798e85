"""A bundle as a controller loads it, written only once it predicts as the bundle does.

The forms (:data:`FORMATS`): the LDA as numbers (``json``, with the C header beside it:
:mod:`chatemg.session.export_spec`), the LDA as a C header (``c``:
:mod:`chatemg.session.export_c`), any classifier as ONNX (``onnx``:
:mod:`chatemg.session.export_onnx`). Every one takes a window of the raw envelope as the
bundle does and computes what :meth:`Bundle.predict` computes; this module, apart from them,
is what makes that a promise rather than a hope:

**Parity is checked before anything is written** (:func:`export`): on a check batch of
:data:`CHECK_WINDOWS` windows (:func:`check_batch`, envelope-like windows of every activity
level) the exported model predicts as the bundle does: the JSON read back through its formula,
the C header compiled with the machine's C compiler and run (where there is none: its numbers
read back from the header and its arithmetic in numpy), the ONNX graph in onnxruntime. A
window may differ only where the bundle's top two probabilities are within :data:`TIE` (a tie
at the export's precision); any other difference is a :class:`BundleError` naming the bundle,
and no file is written.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from chatemg.classifiers import CLASSES
from chatemg.intents import Intent
from chatemg.recording import N_CHANNELS, VALUE_MAX
from chatemg.session.bundle import Bundle, BundleError
from chatemg.session.export_c import c_intents, lda_c_header
from chatemg.session.export_onnx import onnx_intents, onnx_model
from chatemg.session.export_spec import lda_predict, lda_spec

FORMATS = ("json", "c", "onnx")
SUFFIX = {"json": ".json", "c": ".h", "onnx": ".onnx"}
CHECK_WINDOWS = 256  # the parity check's batch
TIE = 1e-3  # top-two probability gap under which the export may pick the other intent


# ---- the parity check -------------------------------------------------------------------------
def check_batch(length: int, n: int = CHECK_WINDOWS, seed: int = 0) -> np.ndarray:
    """``n`` int16 windows ``(n, length, 8)`` shaped like an envelope's, for the parity check:
    per window and channel a resting level (0..60), on about a third of the channels an
    activity on top (50..900, as under a contracting muscle), a random walk of a random
    roughness around it and noise, rounded and clipped to ``0..999``. Seeded: the same batch
    for every export."""
    rng = np.random.default_rng(seed)
    shape = (n, 1, N_CHANNELS)
    level = rng.uniform(0, 60, shape) + (rng.random(shape) < 0.35) * rng.uniform(50, 900, shape)
    walk = np.cumsum(rng.normal(0, 1, (n, length, N_CHANNELS)), axis=1) * rng.uniform(0, 8, shape)
    noise = rng.normal(0, 1, (n, length, N_CHANNELS)) * rng.uniform(0, 20, shape)
    return np.clip(np.rint(level + walk + noise), 0, VALUE_MAX).astype(np.int16)


@dataclass(frozen=True)
class Parity:
    """One exported form's check: on ``windows`` check windows, which the bundle calls
    ``intents`` (a count per label), it predicted alike but at ``ties`` near-ties."""

    form: str
    windows: int
    intents: dict[str, int]
    ties: int

    def line(self) -> str:
        ties = f", {self.ties} near-tie{'s' * (self.ties != 1)} apart" if self.ties else ""
        return f"{self.form} predicts as the bundle{ties}"


def compare(name: str, form: str, bundle_proba: np.ndarray, intents: np.ndarray) -> Parity:
    """``form``'s ``intents`` against the bundle's probabilities of the same windows: equal
    but where the bundle's top two are within :data:`TIE`, or a one-line :class:`BundleError`
    naming the bundle (``name``)."""
    expected = CLASSES[np.argmax(bundle_proba, axis=1)]
    intents = np.asarray(intents, dtype=np.int64).ravel()
    if intents.shape != expected.shape:
        raise BundleError(
            f"{name}: {form} gave {intents.size} intents for {expected.size} check windows;"
            " nothing written"
        )
    differ = np.flatnonzero(intents != expected)
    top_two = np.sort(bundle_proba, axis=1)[:, -2:]
    tied = top_two[:, 1] - top_two[:, 0] < TIE
    wrong = differ[~tied[differ]]
    if wrong.size:
        i = int(wrong[0])
        raise BundleError(
            f"{name}: {form} predicts {wrong.size} of {expected.size} check windows"
            f" unlike the bundle (window {i}: intent {int(intents[i])}, the bundle's"
            f" {int(expected[i])}); nothing written"
        )
    labels, counts = np.unique(expected, return_counts=True)
    named = {Intent(int(k)).label: int(c) for k, c in zip(labels, counts, strict=True)}
    return Parity(form, expected.size, named, int(differ.size))


# ---- the files -------------------------------------------------------------------------------
@dataclass(frozen=True)
class Exported:
    """What :func:`export` wrote and how each written form matched the bundle."""

    paths: list[Path]
    parity: list[Parity]

    def line(self) -> str:
        """``wrote A, B; parity on 256 check windows (relax 120, open 80, close 56): ...``."""
        first = self.parity[0]
        intents = ", ".join(f"{k} {v}" for k, v in first.intents.items())
        checks = "; ".join(p.line() for p in self.parity)
        return (
            f"wrote {', '.join(map(str, self.paths))}; parity on {first.windows} check windows"
            f" (the bundle: {intents}): {checks}"
        )


def export(
    bundle: Bundle,
    fmt: str,
    out: Path,
    *,
    name: str | None = None,
    windows: np.ndarray | None = None,
) -> Exported:
    """Write ``bundle`` as ``fmt`` to ``out`` (``json`` writes the C header beside it) once
    every form written predicts as the bundle does on ``windows`` (default
    :func:`check_batch`); else a :class:`BundleError` naming the bundle (``name``, default
    its classifier) and nothing written."""
    if fmt not in FORMATS:
        raise BundleError(f"unknown export format {fmt!r}; one of {', '.join(FORMATS)}")
    name = name or f"the {bundle.classifier_name} bundle"
    out = Path(out)
    windows = check_batch(bundle.window_length) if windows is None else np.asarray(windows)
    proba = bundle.predict_proba(windows)
    files: dict[Path, bytes] = {}
    parity = []
    if fmt == "onnx":
        model = onnx_model(bundle).SerializeToString()
        parity.append(
            compare(name, "the ONNX graph (onnxruntime)", proba, onnx_intents(model, windows))
        )
        files[out] = model
    else:
        spec = lda_spec(bundle)
        if fmt == "json":
            text = json.dumps(spec, indent=1) + "\n"
            read_back = lda_predict(json.loads(text), windows)
            parity.append(compare(name, "the JSON formula", proba, read_back))
            files[out] = text.encode()
        header = lda_c_header(spec)
        form, intents = c_intents(spec, header, windows)
        parity.append(compare(name, form, proba, intents))
        files[out.with_suffix(".h") if fmt == "json" else out] = header.encode()
    for path, data in files.items():
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(data)
    return Exported(list(files), parity)
