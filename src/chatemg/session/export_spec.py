"""The exported LDA as numbers: what the JSON export states and the formula it computes.

One place for the numbers and the arithmetic that every LDA form shares (the JSON, the C header
of :mod:`chatemg.session.export_c`, the ONNX graph of :mod:`chatemg.session.export_onnx`), so
each form is checked against one formula. A window is ``window_length`` steps x 8 channels of
integers ``0..999`` (the envelope after the bundle's ``preprocessing`` recipe, which the export
carries):

- **LDA on the window** (``lda``, ``lda_svd``): the scaling ``s = x / 999 * 2 - 1`` in float32,
  the ``(L, 8)`` window read time-major into ``L * 8`` features (feature ``t * 8 + c`` = step
  ``t``, channel ``c``), then ``z_k = intercept_k + sum_j coef[k][j] * s_j`` for the 3 intents
  ``k`` (relax, open, close); the intent is ``argmax_k z_k`` (the first on a tie);
- **LDA on window features** (``lda_features``): per channel the features the bundle names
  (MAV, RMS, WL, SSC: :mod:`chatemg.classifiers.features`) on the unscaled window,
  feature-major (``f * 8 + c`` = the ``f``-th feature of channel ``c``), then the same LDA over
  them, in float64 as the bundle computes it (the features of an integer window are exact in
  double precision);
- an intent an LDA never saw has zero coefficients and intercept :data:`ABSENT_INTERCEPT`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from chatemg.classifiers import CLASSES, FeatureLDAClassifier, LDAClassifier, window_features
from chatemg.recording import N_CHANNELS, VALUE_MAX
from chatemg.session.bundle import Bundle, BundleError

ABSENT_INTERCEPT = -1e30  # an intent the LDA never saw: never the argmax
JSON_FORMAT = "chatemg-lda-export-1"
FEATURES_JSON_FORMAT = "chatemg-lda-features-export-1"
#: the features' definitions, as the JSON export states them (x_t = window[t][c], t = 0..L-1)
FEATURE_DEFINITIONS = {
    "MAV": "sum_t |x_t| / L",
    "RMS": "sqrt(sum_t x_t^2 / L)",
    "WL": "sum_{t=1..L-1} |x_t - x_{t-1}|",
    "SSC": "count of t in 1..L-2 with (x_t - x_{t-1}) * (x_t - x_{t+1}) >= ssc_threshold",
}


def lda_weights(classifier: LDAClassifier) -> tuple[np.ndarray, np.ndarray]:
    """``coef`` (3, L * 8) and ``intercepts`` (3,) over every intent, as float64."""
    model = classifier.model_
    classes = np.asarray(model.classes_)
    coef_in, intercept_in = np.asarray(model.coef_, np.float64), np.asarray(model.intercept_)
    if coef_in.shape[0] == 1 and len(classes) == 2:  # scikit-learn's two-class LDA: one row
        coef_in = np.vstack([np.zeros_like(coef_in), coef_in])
        intercept_in = np.array([0.0, float(intercept_in[0])])
    coef = np.zeros((len(CLASSES), coef_in.shape[1]))
    intercepts = np.full(len(CLASSES), ABSENT_INTERCEPT)
    rows = np.searchsorted(CLASSES, classes)
    coef[rows], intercepts[rows] = coef_in, intercept_in
    return coef, intercepts


def reads_raw_windows(classifier: object) -> bool:
    """Whether ``classifier`` is an LDA on the scaled, flattened window itself (``lda``,
    ``lda_svd``), which the window formula computes."""
    return isinstance(classifier, LDAClassifier) and (
        type(classifier)._features is LDAClassifier._features
    )


def reads_window_features(classifier: object) -> bool:
    """Whether ``classifier`` is the LDA on per-channel window features (``lda_features``),
    which the features formula computes (a subclass computing other features is not)."""
    return isinstance(classifier, FeatureLDAClassifier) and (
        type(classifier)._features is FeatureLDAClassifier._features
    )


def lda_spec(bundle: Bundle) -> dict[str, Any]:
    """The JSON export of an LDA bundle, on the window or on its features (see module doc)."""
    classifier = bundle.classifier
    if reads_raw_windows(classifier):
        head = {
            "format": JSON_FORMAT,
            "scaling": {
                "formula": f"s = x / {VALUE_MAX} * 2 - 1 (float32), x the envelope 0..{VALUE_MAX}",
                "value_max": VALUE_MAX,
            },
            "flattening": "feature t * 8 + c is step t (0 oldest), channel c (time-major)",
            "predict": "intent = intents[argmax_k (intercepts[k] + sum_j coef[k][j] * s_j)]",
        }
    elif reads_window_features(classifier):
        head = {
            "format": FEATURES_JSON_FORMAT,
            "features": list(classifier.features),
            "ssc_threshold": float(classifier.ssc_threshold),
            "definitions": {name: FEATURE_DEFINITIONS[name] for name in classifier.features},
            "input": f"x_t = window[t][c], the envelope 0..{VALUE_MAX} (unscaled), t = 0..L-1",
            "flattening": "feature f * 8 + c is features[f] of channel c (feature-major)",
            "predict": "intent = intents[argmax_k (intercepts[k] + sum_j coef[k][j] * f_j)]",
            "precision": "float64 throughout",
        }
    else:
        raise BundleError(
            f"the json and c exports are for LDA bundles (lda, lda_svd, lda_features); this one"
            f" is {bundle.classifier_name!r}: use --format onnx"
        )
    coef, intercepts = lda_weights(classifier)
    return {
        "format": head.pop("format"),
        "classifier": bundle.classifier_name,
        "window_length": bundle.window_length,
        "channels": N_CHANNELS,
        "intents": [int(k) for k in CLASSES],
        "labels": {str(k): v for k, v in bundle.labels.items()},
        **head,
        "preprocessing": bundle.preprocessing,
        "coef": coef.tolist(),
        "intercepts": intercepts.tolist(),
    }


def lda_inputs(spec: dict[str, Any], windows: np.ndarray) -> np.ndarray:
    """What the JSON export's coefficients weigh, of raw windows ``(N, L, 8)``: the scaled
    window (float32) or its features (float64)."""
    windows = np.asarray(windows)
    if spec.get("format") == FEATURES_JSON_FORMAT:
        return window_features(windows, tuple(spec["features"]), spec["ssc_threshold"])
    scaled = windows.astype(np.float32) / np.float32(spec["scaling"]["value_max"])
    return (scaled * np.float32(2) - np.float32(1)).reshape(len(windows), -1)


def lda_predict(spec: dict[str, Any], windows: np.ndarray) -> np.ndarray:
    """The JSON export's formula in numpy: intents of raw windows ``(N, L, 8)``."""
    inputs = lda_inputs(spec, windows).astype(np.float64)
    scores = inputs @ np.asarray(spec["coef"]).T + np.asarray(spec["intercepts"])
    return np.asarray(spec["intents"], dtype=np.int64)[np.argmax(scores, axis=1)]
