"""A bundle as a controller loads it: LDA as numbers (JSON, a C header), any classifier as ONNX.

Every format takes one window of the raw envelope as the bundle does, ``window_length`` steps x
8 channels of integers ``0..999`` (the envelope after the bundle's ``preprocessing`` recipe,
which the export carries), and computes what :meth:`Bundle.predict` computes:

- **LDA on the window** (``lda``, ``lda_svd``; ``json``, ``c``, ``onnx``): the scaling
  ``s = x / 999 * 2 - 1`` in float32, the ``(L, 8)`` window read time-major into ``L * 8``
  features (feature ``t * 8 + c`` = step ``t``, channel ``c``), then
  ``z_k = intercept_k + sum_j coef[k][j] * s_j`` for the 3 intents ``k`` (relax, open, close);
  the intent is ``argmax_k z_k`` (the first on a tie);
- **LDA on window features** (``lda_features``; ``json``, ``c``, ``onnx``): per channel the
  features the bundle names (MAV, RMS, WL, SSC: :mod:`chatemg.classifiers.features`) on the
  unscaled window, feature-major (``f * 8 + c`` = the ``f``-th feature of channel ``c``), then
  the same LDA over them, in float64 as the bundle computes it (the C header and the ONNX graph
  too: the features of an integer window are exact in double precision);
- an intent an LDA never saw has zero coefficients and intercept :data:`ABSENT_INTERCEPT`;
- **ONNX** (``onnx``: both LDAs, random forest via skl2onnx, transformer via ``torch.onnx``):
  input ``windows`` float32 ``(N, L, 8)`` of raw envelope values (the scaling or the features
  in the graph), outputs ``probabilities`` ``(N, 3)`` float32 and ``intent`` ``(N,)`` int64
  (the argmax), opset :data:`OPSET`.

**Parity is checked before anything is written** (:func:`export`): on a check batch of
:data:`CHECK_WINDOWS` windows (:func:`check_batch`, envelope-like windows of every activity
level) the exported model predicts as the bundle does: the JSON read back through its formula,
the C header compiled with the machine's C compiler and run (where there is none: its numbers
read back from the header and its arithmetic in numpy), the ONNX graph in onnxruntime. A
window may differ only where the bundle's top two probabilities are within :data:`TIE` (a tie
at the export's precision); any other difference is a :class:`BundleError` naming the bundle,
and no file is written.

onnx, skl2onnx and onnxruntime are the optional extra ``chatemg[export]``.
"""

from __future__ import annotations

import io
import json
import os
import re
import shlex
import shutil
import subprocess
import tempfile
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from chatemg.classifiers import (
    CLASSES,
    FeatureLDAClassifier,
    LDAClassifier,
    RandomForestIntentClassifier,
    TransformerClassifier,
    window_features,
)
from chatemg.intents import Intent
from chatemg.recording import N_CHANNELS, VALUE_MAX
from chatemg.session.bundle import Bundle, BundleError

FORMATS = ("json", "c", "onnx")
OPSET = 17  # torch.onnx's TorchScript exporter and skl2onnx both write it; onnxruntime runs it
ML_OPSET = 3  # ai.onnx.ml, the tree ensembles'
ABSENT_INTERCEPT = -1e30  # an intent the LDA never saw: never the argmax
JSON_FORMAT = "chatemg-lda-export-1"
FEATURES_JSON_FORMAT = "chatemg-lda-features-export-1"
SUFFIX = {"json": ".json", "c": ".h", "onnx": ".onnx"}
CHECK_WINDOWS = 256  # the parity check's batch
TIE = 1e-3  # top-two probability gap under which the export may pick the other intent
#: the features' definitions, as the JSON export states them (x_t = window[t][c], t = 0..L-1)
FEATURE_DEFINITIONS = {
    "MAV": "sum_t |x_t| / L",
    "RMS": "sqrt(sum_t x_t^2 / L)",
    "WL": "sum_{t=1..L-1} |x_t - x_{t-1}|",
    "SSC": "count of t in 1..L-2 with (x_t - x_{t-1}) * (x_t - x_{t+1}) >= ssc_threshold",
}


def _needs_extra(package: str) -> BundleError:
    return BundleError(
        f"exporting needs {package}, which is not installed: pip install 'chatemg[export]'"
    )


# ---- LDA as numbers ------------------------------------------------------------------------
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


def _c_array(values: np.ndarray, double: bool = False) -> str:
    """C initialiser numbers, 8 a line: float32 (``1.0e+00f``) or exact doubles (``repr``)."""
    if double:
        numbers = [repr(float(v)) for v in np.asarray(values, np.float64).ravel()]
    else:
        numbers = [f"{float(v):.8e}f" for v in np.asarray(values, np.float32).ravel()]
    return ",\n    ".join(", ".join(numbers[i : i + 8]) for i in range(0, len(numbers), 8))


def lda_c_header(spec: dict[str, Any]) -> str:
    """The JSON export's numbers as a C header: const arrays and a ``chatemg_predict``."""
    if spec.get("format") == FEATURES_JSON_FORMAT:
        return _features_c_header(spec)
    return _window_c_header(spec)


def _window_c_header(spec: dict[str, Any]) -> str:
    """The window LDA's header: float32 arrays, the scaling and the dot product in float."""
    length, channels = spec["window_length"], spec["channels"]
    n_features, n_intents = length * channels, len(spec["intents"])
    coef = "},\n  {\n    ".join(_c_array(row) for row in spec["coef"])
    labels = ", ".join(json.dumps(spec["labels"][str(k)]) for k in spec["intents"])
    return f"""\
/* chatemg-export: the {spec["classifier"]!s} intent classifier of a chatemg bundle (LDA).
 *
 * Input: one window of the envelope, window[t][c] for step t (0 oldest) and channel c,
 * integers 0..{VALUE_MAX}, after the bundle's preprocessing (see the JSON export).
 * Predict: s_j = x_j / {VALUE_MAX} * 2 - 1 with j = t * {channels} + c;
 *          z_k = chatemg_intercepts[k] + sum_j chatemg_coef[k][j] * s_j;
 *          intent = chatemg_intents[argmax_k z_k] (the first on a tie).
 * The numbers are float32 roundings of the JSON export's (which are float64).
 */
#ifndef CHATEMG_LDA_H
#define CHATEMG_LDA_H

#define CHATEMG_WINDOW_LENGTH {length}
#define CHATEMG_CHANNELS {channels}
#define CHATEMG_FEATURES {n_features}
#define CHATEMG_INTENTS {n_intents}

static const int chatemg_intents[CHATEMG_INTENTS] = {{{", ".join(map(str, spec["intents"]))}}};
static const char *const chatemg_labels[CHATEMG_INTENTS] = {{{labels}}};

static const float chatemg_intercepts[CHATEMG_INTENTS] = {{
    {_c_array(spec["intercepts"])}
}};

static const float chatemg_coef[CHATEMG_INTENTS][CHATEMG_FEATURES] = {{
  {{
    {coef}}}
}};

/* The intent code of one window (see above). */
static inline int chatemg_predict(const short window[CHATEMG_WINDOW_LENGTH][CHATEMG_CHANNELS])
{{
    int best = 0;
    float best_score = 0.0f;
    for (int k = 0; k < CHATEMG_INTENTS; ++k) {{
        float z = chatemg_intercepts[k];
        for (int t = 0; t < CHATEMG_WINDOW_LENGTH; ++t)
            for (int c = 0; c < CHATEMG_CHANNELS; ++c)
                z += chatemg_coef[k][t * CHATEMG_CHANNELS + c]
                     * ((float)window[t][c] / {VALUE_MAX}.0f * 2.0f - 1.0f);
        if (k == 0 || z > best_score) {{
            best = k;
            best_score = z;
        }}
    }}
    return chatemg_intents[best];
}}

#endif /* CHATEMG_LDA_H */
"""


#: the C statement that stores each feature of channel ``c`` from the loop's sums
_C_FEATURE = {
    "MAV": "total / CHATEMG_WINDOW_LENGTH",
    "RMS": "sqrt(squares / CHATEMG_WINDOW_LENGTH)",
    "WL": "length",
    "SSC": "turns",
}


def _features_c_header(spec: dict[str, Any]) -> str:
    """The features LDA's header: the features and the LDA in double, as the bundle."""
    length, channels, names = spec["window_length"], spec["channels"], spec["features"]
    n_features, n_intents = len(names) * channels, len(spec["intents"])
    coef = "},\n  {\n    ".join(_c_array(row, double=True) for row in spec["coef"])
    labels = ", ".join(json.dumps(spec["labels"][str(k)]) for k in spec["intents"])
    stores = "\n".join(
        f"        f[{i} * CHATEMG_CHANNELS + c] = {_C_FEATURE[name]}; /* {name} */"
        for i, name in enumerate(names)
    )
    definitions = "\n".join(f" *   {name} = {FEATURE_DEFINITIONS[name]}" for name in names)
    return f"""\
/* chatemg-export: the {spec["classifier"]!s} intent classifier of a chatemg bundle (LDA on
 * per-channel window features).
 *
 * Input: one window of the envelope, window[t][c] for step t (0 oldest) and channel c,
 * integers 0..{VALUE_MAX}, after the bundle's preprocessing (see the JSON export).
 * Features of channel c, with x_t = window[t][c] (unscaled) over the L steps, feature-major
 * (f[i * {channels} + c] is the i-th of {", ".join(names)}):
{definitions}
 *   (ssc_threshold = CHATEMG_SSC_THRESHOLD)
 * Predict: z_k = chatemg_intercepts[k] + sum_j chatemg_coef[k][j] * f_j;
 *          intent = chatemg_intents[argmax_k z_k] (the first on a tie).
 * All in double, as the bundle computes it; the numbers are the JSON export's, exactly.
 */
#ifndef CHATEMG_LDA_H
#define CHATEMG_LDA_H

#include <math.h>

#define CHATEMG_WINDOW_LENGTH {length}
#define CHATEMG_CHANNELS {channels}
#define CHATEMG_FEATURES {n_features}
#define CHATEMG_INTENTS {n_intents}
#define CHATEMG_SSC_THRESHOLD {float(spec["ssc_threshold"])!r}

static const int chatemg_intents[CHATEMG_INTENTS] = {{{", ".join(map(str, spec["intents"]))}}};
static const char *const chatemg_labels[CHATEMG_INTENTS] = {{{labels}}};

static const double chatemg_intercepts[CHATEMG_INTENTS] = {{
    {_c_array(spec["intercepts"], double=True)}
}};

static const double chatemg_coef[CHATEMG_INTENTS][CHATEMG_FEATURES] = {{
  {{
    {coef}}}
}};

/* The features of one window (see above). */
static inline void chatemg_features(
    const short window[CHATEMG_WINDOW_LENGTH][CHATEMG_CHANNELS], double f[CHATEMG_FEATURES])
{{
    for (int c = 0; c < CHATEMG_CHANNELS; ++c) {{
        double total = 0.0, squares = 0.0, length = 0.0, turns = 0.0;
        for (int t = 0; t < CHATEMG_WINDOW_LENGTH; ++t) {{
            double x = window[t][c];
            total += fabs(x);
            squares += x * x;
            if (t > 0)
                length += fabs(x - window[t - 1][c]);
            if (t > 0 && t + 1 < CHATEMG_WINDOW_LENGTH
                && (x - window[t - 1][c]) * (x - window[t + 1][c]) >= CHATEMG_SSC_THRESHOLD)
                turns += 1.0;
        }}
{stores}
    }}
}}

/* The intent code of one window (see above). */
static inline int chatemg_predict(const short window[CHATEMG_WINDOW_LENGTH][CHATEMG_CHANNELS])
{{
    double f[CHATEMG_FEATURES];
    int best = 0;
    double best_score = 0.0;
    chatemg_features(window, f);
    for (int k = 0; k < CHATEMG_INTENTS; ++k) {{
        double z = chatemg_intercepts[k];
        for (int j = 0; j < CHATEMG_FEATURES; ++j)
            z += chatemg_coef[k][j] * f[j];
        if (k == 0 || z > best_score) {{
            best = k;
            best_score = z;
        }}
    }}
    return chatemg_intents[best];
}}

#endif /* CHATEMG_LDA_H */
"""


# ---- ONNX ------------------------------------------------------------------------------------
def onnx_model(bundle: Bundle) -> Any:
    """The bundle's classifier as an ONNX ``ModelProto`` (see module doc)."""
    try:
        import onnx
    except ImportError:
        raise _needs_extra("onnx") from None
    classifier = bundle.classifier
    if isinstance(classifier, TransformerClassifier):
        model = _transformer_onnx(classifier, bundle.window_length)
    elif reads_raw_windows(classifier):
        model = _lda_onnx(*lda_weights(classifier), bundle.window_length)
    elif reads_window_features(classifier):
        model = _features_onnx(classifier, bundle.window_length)
    elif isinstance(classifier, RandomForestIntentClassifier):
        model = _forest_onnx(classifier, bundle.window_length)
    else:
        raise BundleError(f"no ONNX export for a {type(classifier).__name__} bundle")
    model.doc_string = f"chatemg-export of a {bundle.classifier_name} bundle"
    for key, value in {
        "classifier": bundle.classifier_name,
        "window_length": str(bundle.window_length),
        "labels": json.dumps({str(k): v for k, v in bundle.labels.items()}),
        "preprocessing": json.dumps(bundle.preprocessing, default=str),
    }.items():
        model.metadata_props.append(onnx.StringStringEntryProto(key=key, value=value))
    onnx.checker.check_model(model)
    return model


def _scaling_nodes(length: int) -> tuple[list, list]:
    """``windows`` (N, L, 8) raw -> ``features`` (N, L * 8) scaled: nodes and initialisers."""
    from onnx import helper, numpy_helper

    constants = {
        "value_max": np.array(VALUE_MAX, np.float32),
        "two": np.array(2, np.float32),
        "one": np.array(1, np.float32),
        "flat_shape": np.array([-1, length * N_CHANNELS], np.int64),
    }
    nodes = [
        helper.make_node("Div", ["windows", "value_max"], ["unit"]),
        helper.make_node("Mul", ["unit", "two"], ["doubled"]),
        helper.make_node("Sub", ["doubled", "one"], ["scaled"]),
        helper.make_node("Reshape", ["scaled", "flat_shape"], ["features"]),
    ]
    return nodes, [numpy_helper.from_array(v, k) for k, v in constants.items()]


def _graph_model(
    nodes: list, initializers: list, length: int, opsets: dict[str, int], scores: str = ""
) -> Any:
    """The graph ``windows -> probabilities, intent``, given nodes that end in probabilities;
    the intent is the argmax of ``scores`` (a tensor the nodes compute), else of them."""
    from onnx import TensorProto, helper

    argmax = helper.make_node("ArgMax", [scores or "probabilities"], ["intent"], axis=1, keepdims=0)
    nodes = [*nodes, argmax]
    graph = helper.make_graph(
        nodes,
        "chatemg",
        [helper.make_tensor_value_info("windows", TensorProto.FLOAT, ["N", length, N_CHANNELS])],
        [
            helper.make_tensor_value_info("probabilities", TensorProto.FLOAT, ["N", len(CLASSES)]),
            helper.make_tensor_value_info("intent", TensorProto.INT64, ["N"]),
        ],
        initializers,
    )
    imports = [helper.make_opsetid(domain, version) for domain, version in opsets.items()]
    return helper.make_model(graph, opset_imports=imports, producer_name="chatemg-export")


def _lda_onnx(coef: np.ndarray, intercepts: np.ndarray, length: int) -> Any:
    from onnx import helper, numpy_helper

    nodes, initializers = _scaling_nodes(length)
    nodes += [
        helper.make_node("Gemm", ["features", "coef", "intercepts"], ["scores"], transB=1),
        helper.make_node("Softmax", ["scores"], ["probabilities"], axis=1),
    ]
    initializers += [
        numpy_helper.from_array(coef.astype(np.float32), "coef"),
        numpy_helper.from_array(intercepts.astype(np.float32), "intercepts"),
    ]
    return _graph_model(nodes, initializers, length, {"": OPSET})


def _features_onnx(classifier: FeatureLDAClassifier, length: int) -> Any:
    """The window features (module doc) and the LDA over them, in double as the bundle."""
    from onnx import TensorProto, helper, numpy_helper

    coef, intercepts = lda_weights(classifier)
    constants = {
        "axis_t": np.array([1], np.int64),
        "ssc_threshold": np.array(classifier.ssc_threshold, np.float64),
        "coef": coef,
        "intercepts": intercepts,
    }
    for name, (start, stop) in {
        "from1": (1, length), "upto1": (0, length - 1), "mid": (1, length - 1),
        "upto2": (0, length - 2), "from2": (2, length),
    }.items():  # fmt: skip
        constants[f"{name}_start"] = np.array([start], np.int64)
        constants[f"{name}_stop"] = np.array([stop], np.int64)

    def part(name: str) -> Any:  # x[:, start:stop] along the steps
        return helper.make_node("Slice", ["x", f"{name}_start", f"{name}_stop", "axis_t"], [name])

    nodes = [
        helper.make_node("Cast", ["windows"], ["x"], to=TensorProto.DOUBLE),
        helper.make_node("Abs", ["x"], ["abs"]),
        helper.make_node("ReduceMean", ["abs"], ["MAV"], axes=[1], keepdims=0),
        helper.make_node("Mul", ["x", "x"], ["squares"]),
        helper.make_node("ReduceMean", ["squares"], ["mean_square"], axes=[1], keepdims=0),
        helper.make_node("Sqrt", ["mean_square"], ["RMS"]),
        *map(part, ("from1", "upto1", "mid", "upto2", "from2")),
        helper.make_node("Sub", ["from1", "upto1"], ["steps"]),
        helper.make_node("Abs", ["steps"], ["step_sizes"]),
        helper.make_node("ReduceSum", ["step_sizes", "axis_t"], ["WL"], keepdims=0),
        helper.make_node("Sub", ["mid", "upto2"], ["rise"]),
        helper.make_node("Sub", ["mid", "from2"], ["fall"]),
        helper.make_node("Mul", ["rise", "fall"], ["turn"]),
        helper.make_node("GreaterOrEqual", ["turn", "ssc_threshold"], ["is_turn"]),
        helper.make_node("Cast", ["is_turn"], ["turns"], to=TensorProto.DOUBLE),
        helper.make_node("ReduceSum", ["turns", "axis_t"], ["SSC"], keepdims=0),
        helper.make_node("Concat", list(classifier.features), ["features"], axis=1),
        helper.make_node("Gemm", ["features", "coef", "intercepts"], ["scores"], transB=1),
        helper.make_node("Softmax", ["scores"], ["probabilities64"], axis=1),
        helper.make_node("Cast", ["probabilities64"], ["probabilities"], to=TensorProto.FLOAT),
    ]
    initializers = [numpy_helper.from_array(v, k) for k, v in constants.items()]
    return _graph_model(nodes, initializers, length, {"": OPSET}, scores="scores")


def _forest_onnx(classifier: RandomForestIntentClassifier, length: int) -> Any:
    """Each forest by skl2onnx, their class columns spread over the 3 intents, tree-weighted."""
    try:
        from onnx import compose, helper, numpy_helper
        from skl2onnx import to_onnx
    except ImportError:
        raise _needs_extra("skl2onnx") from None
    nodes, initializers = _scaling_nodes(length)
    n_trees = sum(len(f.estimators_) for f in classifier.forests_)
    opsets, parts = {"": OPSET, "ai.onnx.ml": ML_OPSET}, []
    sample = np.zeros((1, length * N_CHANNELS), np.float32)
    for i, forest in enumerate(classifier.forests_):
        sub = to_onnx(forest, sample, options={id(forest): {"zipmap": False}}, target_opset=opsets)
        sub = compose.add_prefix(sub, f"forest{i}_")
        (inp,) = sub.graph.input
        nodes.append(helper.make_node("Identity", ["features"], [inp.name]))
        nodes.extend(sub.graph.node)
        initializers.extend(sub.graph.initializer)
        proba = next(o.name for o in sub.graph.output if o.name.endswith("probabilities"))
        spread = np.zeros((len(forest.classes_), len(CLASSES)), np.float32)
        spread[np.arange(len(forest.classes_)), np.searchsorted(CLASSES, forest.classes_)] = (
            len(forest.estimators_) / n_trees
        )
        initializers.append(numpy_helper.from_array(spread, f"forest{i}_spread"))
        nodes.append(helper.make_node("MatMul", [proba, f"forest{i}_spread"], [f"vote{i}"]))
        parts.append(f"vote{i}")
    if len(parts) == 1:
        nodes.append(helper.make_node("Identity", parts, ["probabilities"]))
    else:
        nodes.append(helper.make_node("Sum", parts, ["probabilities"]))
    return _graph_model(nodes, initializers, length, opsets)


def _transformer_onnx(classifier: TransformerClassifier, length: int) -> Any:
    import onnx
    import torch

    network = classifier.network_.eval().cpu()

    class Exported(torch.nn.Module):
        """Raw windows -> (probabilities, intent), the scaling inside the graph."""

        def __init__(self) -> None:
            super().__init__()
            self.network = network

        def forward(self, windows: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
            scaled = windows / float(VALUE_MAX) * 2.0 - 1.0
            probabilities = torch.softmax(self.network(scaled), dim=1)
            return probabilities, torch.argmax(probabilities, dim=1)

    buffer = io.BytesIO()
    example = torch.zeros(2, length, N_CHANNELS, dtype=torch.float32)
    # the TorchScript exporter (dynamo=False): the torch.export one needs onnxscript; its
    # tracer warns of the window's fixed length and head width, which the graph does fix
    with torch.no_grad(), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(
            Exported(), (example,), buffer, dynamo=False, opset_version=OPSET,
            input_names=["windows"], output_names=["probabilities", "intent"],
            dynamic_axes={"windows": {0: "N"}, "probabilities": {0: "N"}, "intent": {0: "N"}},
        )  # fmt: skip
    return onnx.load_from_string(buffer.getvalue())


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


def onnx_intents(model: bytes, windows: np.ndarray) -> np.ndarray:
    """onnxruntime's ``intent`` for ``windows``, one thread, the CPU."""
    try:
        import onnxruntime
    except ImportError:
        raise _needs_extra("onnxruntime") from None
    options = onnxruntime.SessionOptions()
    options.intra_op_num_threads = options.inter_op_num_threads = 1
    options.log_severity_level = 3  # errors only: the graph's unused branches are fine
    session = onnxruntime.InferenceSession(model, options, providers=["CPUExecutionProvider"])
    _, intents = session.run(None, {"windows": np.asarray(windows, np.float32)})
    return intents


def c_compiler() -> list[str] | None:
    """``$CC`` (split as a shell would), else ``cc``, ``gcc`` or ``clang`` on the PATH."""
    if os.environ.get("CC"):
        return shlex.split(os.environ["CC"])
    found = next(filter(None, map(shutil.which, ("cc", "gcc", "clang"))), None)
    return [found] if found else None


_C_MAIN = """\
#include <stdio.h>
#include "chatemg.h"
int main(void)
{
    short w[CHATEMG_WINDOW_LENGTH][CHATEMG_CHANNELS];
    while (fread(w, sizeof w, 1, stdin) == 1)
        printf("%d\\n", chatemg_predict(w));
    return 0;
}
"""


def compiled_intents(header: str, windows: np.ndarray, compiler: list[str]) -> np.ndarray:
    """The header's ``chatemg_predict``, compiled and run on ``windows`` (little-endian int16,
    the layout ``short window[L][8]`` has on the machines chatemg runs on). A compiler or
    program that fails is a :class:`RuntimeError` with its first line of complaint."""
    with tempfile.TemporaryDirectory(prefix="chatemg-export-") as folder:
        (Path(folder) / "chatemg.h").write_text(header)
        (Path(folder) / "main.c").write_text(_C_MAIN)
        program = str(Path(folder) / "predict")
        try:
            subprocess.run(
                [*compiler, "-O1", "-std=c99", "-o", program, "main.c", "-lm"],
                cwd=folder, capture_output=True, check=True, timeout=120,
            )  # fmt: skip
            printed = subprocess.run(
                [program], input=np.asarray(windows, "<i2").tobytes(), capture_output=True,
                check=True, timeout=120,
            ).stdout  # fmt: skip
        except subprocess.CalledProcessError as exc:
            lines = exc.stderr.decode(errors="replace").strip().splitlines()
            raise RuntimeError(lines[0] if lines else f"exit status {exc.returncode}") from None
        except (OSError, subprocess.TimeoutExpired) as exc:
            raise RuntimeError(str(exc)) from None
    return np.array(printed.split(), dtype=np.int64)


def c_intents(spec: dict[str, Any], header: str, windows: np.ndarray) -> tuple[str, np.ndarray]:
    """How the header was checked and its intents for ``windows``: compiled and run
    (:func:`c_compiler`), else, with no compiler or one that fails, its numbers in numpy
    (:func:`header_intents`)."""
    compiler = c_compiler()
    if compiler is not None:
        try:
            intents = compiled_intents(header, windows, compiler)
        except RuntimeError as exc:
            why = f"{Path(compiler[0]).name} failed: {exc}"
        else:
            return f"the C header (compiled with {Path(compiler[0]).name})", intents
    else:
        why = "no C compiler found"
    return f"the C header (its numbers in numpy: {why})", header_intents(spec, header, windows)


def _header_numbers(header: str, name: str) -> np.ndarray:
    """The numbers of the C array ``name`` as the header writes them."""
    body = header.split(f"{name}[CHATEMG_INTENTS]", 1)[1].split("= {", 1)[1].split("};", 1)[0]
    return np.array(re.findall(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?", body), np.float64)


def header_intents(spec: dict[str, Any], header: str, windows: np.ndarray) -> np.ndarray:
    """The header's arithmetic in numpy on its own numbers, read back from its text: float32
    for the window LDA, float64 for the features LDA (where no C compiler is at hand)."""
    intercepts = _header_numbers(header, "chatemg_intercepts")
    coef = _header_numbers(header, "chatemg_coef").reshape(len(intercepts), -1)
    inputs = lda_inputs(spec, windows)
    if spec.get("format") != FEATURES_JSON_FORMAT:
        inputs, coef, intercepts = (a.astype(np.float32) for a in (inputs, coef, intercepts))
    scores = inputs @ coef.T + intercepts
    return np.asarray(spec["intents"], dtype=np.int64)[np.argmax(scores, axis=1)]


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
