"""A bundle as a controller loads it: LDA as numbers (JSON, a C header), any classifier as ONNX.

Every format takes one window of the raw envelope as the bundle does, ``window_length`` steps x
8 channels of integers ``0..999`` (the envelope after the bundle's ``preprocessing`` recipe,
which the export carries), and computes what :meth:`Bundle.predict` computes:

- **scaling and flattening**: ``s = x / 999 * 2 - 1`` in float32, then the ``(L, 8)`` window
  read time-major into ``L * 8`` features, feature ``t * 8 + c`` = step ``t``, channel ``c``;
- **LDA** (``json``, ``c``): ``z_k = intercept_k + sum_j coef[k][j] * s_j`` for the 3 intents
  ``k`` (relax, open, close); the intent is ``argmax_k z_k`` (the first on a tie). An intent the
  classifier never saw has zero coefficients and intercept :data:`ABSENT_INTERCEPT`;
- **ONNX** (``onnx``: LDA, random forest via skl2onnx, transformer via ``torch.onnx``): input
  ``windows`` float32 ``(N, L, 8)`` of raw envelope values (the scaling is in the graph),
  outputs ``probabilities`` ``(N, 3)`` and ``intent`` ``(N,)`` int64 (the argmax), opset
  :data:`OPSET`.

onnx, skl2onnx and onnxruntime are the optional extra ``chatemg[export]``.
"""

from __future__ import annotations

import io
import json
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from chatemg.classifiers import (
    CLASSES,
    LDAClassifier,
    RandomForestIntentClassifier,
    TransformerClassifier,
)
from chatemg.recording import N_CHANNELS, VALUE_MAX
from chatemg.session.bundle import Bundle, BundleError

FORMATS = ("json", "c", "onnx")
OPSET = 17  # torch.onnx's TorchScript exporter and skl2onnx both write it; onnxruntime runs it
ML_OPSET = 3  # ai.onnx.ml, the tree ensembles'
ABSENT_INTERCEPT = -1e30  # an intent the LDA never saw: never the argmax
JSON_FORMAT = "chatemg-lda-export-1"
SUFFIX = {"json": ".json", "c": ".h", "onnx": ".onnx"}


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
    """Whether ``classifier`` is an LDA on the scaled, flattened window itself, which is all
    the JSON formula and the hand-built ONNX graph compute: a subclass that fits on features
    of the window (``lda_features``) would be exported wrong, so it is not exported."""
    return isinstance(classifier, LDAClassifier) and (
        type(classifier)._features is LDAClassifier._features
    )


def lda_spec(bundle: Bundle) -> dict[str, Any]:
    """The JSON export of an LDA bundle (see module doc)."""
    if not reads_raw_windows(bundle.classifier):
        raise BundleError(
            f"the json and c exports are for LDA bundles; this one is"
            f" {bundle.classifier_name!r}: use --format onnx"
        )
    coef, intercepts = lda_weights(bundle.classifier)
    return {
        "format": JSON_FORMAT,
        "classifier": bundle.classifier_name,
        "window_length": bundle.window_length,
        "channels": N_CHANNELS,
        "intents": [int(k) for k in CLASSES],
        "labels": {str(k): v for k, v in bundle.labels.items()},
        "scaling": {
            "formula": f"s = x / {VALUE_MAX} * 2 - 1 (float32), x the envelope 0..{VALUE_MAX}",
            "value_max": VALUE_MAX,
        },
        "flattening": "feature t * 8 + c is step t (0 oldest), channel c (time-major)",
        "predict": "intent = intents[argmax_k (intercepts[k] + sum_j coef[k][j] * s_j)]",
        "preprocessing": bundle.preprocessing,
        "coef": coef.tolist(),
        "intercepts": intercepts.tolist(),
    }


def lda_predict(spec: dict[str, Any], windows: np.ndarray) -> np.ndarray:
    """The JSON export's formula in numpy: intents of raw windows ``(N, L, 8)``."""
    windows = np.asarray(windows)
    scaled = windows.astype(np.float32) / np.float32(spec["scaling"]["value_max"])
    scaled = (scaled * np.float32(2) - np.float32(1)).reshape(len(windows), -1)
    scores = scaled.astype(np.float64) @ np.asarray(spec["coef"]).T + np.asarray(spec["intercepts"])
    return np.asarray(spec["intents"], dtype=np.int64)[np.argmax(scores, axis=1)]


def _c_array(values: np.ndarray) -> str:
    numbers = [f"{float(v):.8e}f" for v in np.asarray(values, np.float32).ravel()]
    return ",\n    ".join(", ".join(numbers[i : i + 8]) for i in range(0, len(numbers), 8))


def lda_c_header(spec: dict[str, Any]) -> str:
    """The JSON export's numbers as a C header: const float arrays and a predict function."""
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


def _graph_model(nodes: list, initializers: list, length: int, opsets: dict[str, int]) -> Any:
    """The graph ``windows -> probabilities, intent``, given nodes that end in probabilities."""
    from onnx import TensorProto, helper

    nodes = [*nodes, helper.make_node("ArgMax", ["probabilities"], ["intent"], axis=1, keepdims=0)]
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


# ---- the files -------------------------------------------------------------------------------
def export(bundle: Bundle, fmt: str, out: Path) -> list[Path]:
    """Write ``bundle`` as ``fmt`` to ``out``; ``json`` writes the C header beside it."""
    if fmt not in FORMATS:
        raise BundleError(f"unknown export format {fmt!r}; one of {', '.join(FORMATS)}")
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    if fmt == "onnx":
        out.write_bytes(onnx_model(bundle).SerializeToString())
        return [out]
    spec = lda_spec(bundle)
    header = out.with_suffix(".h") if fmt == "json" else out
    written = []
    if fmt == "json":
        out.write_text(json.dumps(spec, indent=1) + "\n")
        written.append(out)
    header.write_text(lda_c_header(spec))
    return [*written, header]
