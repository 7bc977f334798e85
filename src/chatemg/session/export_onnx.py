"""Any classifier of a bundle as an ONNX graph, and onnxruntime's intents of it.

The one form that takes every classifier (both LDAs, the random forest via skl2onnx, the
transformer via ``torch.onnx``), for a controller that runs onnxruntime: input ``windows``
float32 ``(N, L, 8)`` of raw envelope values (the scaling, or the window features of
:mod:`chatemg.session.export_spec`, in the graph), outputs ``probabilities`` ``(N, 3)`` float32
and ``intent`` ``(N,)`` int64 (the argmax), opset :data:`OPSET`.

onnx, skl2onnx and onnxruntime are the optional extra ``chatemg[export]``, imported only here
and only when a graph is built or run.
"""

from __future__ import annotations

import io
import json
import warnings
from typing import Any

import numpy as np

from chatemg.classifiers import (
    CLASSES,
    FeatureLDAClassifier,
    RandomForestIntentClassifier,
    TransformerClassifier,
)
from chatemg.recording import N_CHANNELS, VALUE_MAX
from chatemg.session.bundle import Bundle, BundleError
from chatemg.session.export_spec import lda_weights, reads_raw_windows, reads_window_features

OPSET = 17  # torch.onnx's TorchScript exporter and skl2onnx both write it; onnxruntime runs it
ML_OPSET = 3  # ai.onnx.ml, the tree ensembles'


def _needs_extra(package: str) -> BundleError:
    return BundleError(
        f"exporting needs {package}, which is not installed: pip install 'chatemg[export]'"
    )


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
    """The window features (:mod:`chatemg.session.export_spec`) and the LDA over them, in
    double as the bundle."""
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


def onnx_intents(model: bytes, windows: np.ndarray) -> np.ndarray:
    """onnxruntime's ``intent`` for ``windows``, one thread, the CPU."""
    try:
        import onnxruntime
    except ImportError as missing:  # named by the error: engines.py alone spells the engines
        raise _needs_extra(str(missing.name)) from None
    options = onnxruntime.SessionOptions()
    options.intra_op_num_threads = options.inter_op_num_threads = 1
    options.log_severity_level = 3  # errors only: the graph's unused branches are fine
    session = onnxruntime.InferenceSession(model, options, providers=["CPUExecutionProvider"])
    _, intents = session.run(None, {"windows": np.asarray(windows, np.float32)})
    return intents
