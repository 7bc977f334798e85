"""The static decoding step on OpenVINO (``generator.compile: openvino``, the ``[openvino]`` extra).

OpenVINO registers a ``torch.compile`` backend (``import openvino.torch``): dynamo captures
:func:`~chatemg.generators.decoding.static_decoder.static_step` as it does for inductor, one
graph per chunk shape and block, and OpenVINO compiles each graph for its CPU plugin instead of
inductor emitting C++. The cache writes stay in place, as with inductor: dynamo's graph returns
the updated layers and the backend's wrapper copies them back into the graph inputs.

Measured on the ``chatemg`` preset (benchmarks/generation.md): slower than inductor, so
``auto`` does not pick it; it is here to be measured and for machines where OpenVINO's kernels
win (recent Intel CPUs). The package is imported only when this engine runs.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import cache

import torch

from chatemg.generators.decoding import static_decoder


@cache
def openvino_step() -> Callable[..., torch.Tensor]:
    """:func:`~chatemg.generators.decoding.static_decoder.static_step` through OpenVINO's
    ``torch.compile`` backend, made once per process: float32 inference precision (on a CPU
    with bf16 units OpenVINO would otherwise round the step to bf16, far past the 1e-4 the
    logits must keep) at torch's intra-op thread count (OpenVINO's own default is every core,
    which a shared machine's other jobs want)."""
    try:
        import openvino.torch  # noqa: F401  (registers the "openvino" backend)
    except ImportError as error:
        raise ImportError(
            "generator.compile: openvino needs pip install chatemg[openvino]"
        ) from error
    config = {
        "INFERENCE_PRECISION_HINT": "f32",
        "INFERENCE_NUM_THREADS": str(torch.get_num_threads()),
    }
    return static_decoder.compile_static_step("openvino", {"device": "CPU", "config": config})
