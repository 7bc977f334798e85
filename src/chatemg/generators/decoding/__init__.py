"""Completing prompts with a trained two-branch network, fast: the rooms' top floor below the
generators themselves.

``decoder``: the inference-only network with a key-value cache over the channel rotations
(``attention`` its two-set attention); ``static_decoder``: its step at fixed shapes for
``torch.compile``; ``engines``: ``generator.compile``'s modes and the one table of the engines
that run that step; ``openvino_engine``, ``onnx_engine``: the step on OpenVINO and ONNX Runtime
(optional extras, imported only when a sampling call names them); ``sampling``: the sampler and
its memory plan; ``cost``: bytes and FLOPs per window, which the generation benchmark holds the
decoder to.
"""

from chatemg.generators.decoding import (
    attention,
    cost,
    decoder,
    engines,
    onnx_engine,
    openvino_engine,
    sampling,
    static_decoder,
)

__all__ = [
    "attention",
    "cost",
    "decoder",
    "engines",
    "onnx_engine",
    "openvino_engine",
    "sampling",
    "static_decoder",
]
