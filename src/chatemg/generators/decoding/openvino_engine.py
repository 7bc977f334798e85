"""The static decoding step on OpenVINO (``generator.compile: openvino``, the ``[openvino]`` extra).

OpenVINO registers a ``torch.compile`` backend (``import openvino.torch``): dynamo captures
:func:`~chatemg.generators.decoding.static_decoder.static_step` as it does for inductor, one
graph per chunk shape and block, and OpenVINO compiles each graph for its CPU plugin instead of
inductor emitting C++. OpenVINO's partitioner leaves the ops it does not take (the cache write,
the in-place ones, the fused CPU attention) to torch, which runs them eagerly between
OpenVINO's regions: the cache is still written in place.

Measured on the ``chatemg`` preset (benchmarks/generation.md): 0.30x inductor's windows per
second, slower than the eager step too (half of the step is those torch ops, and OpenVINO's
own regions take twice inductor's whole step), so ``auto`` does not pick it. The package is
imported only when this engine runs; :mod:`~chatemg.generators.decoding.engines` compiles the
step with the options here.
"""

from __future__ import annotations

from typing import Any

import torch


def backend_options() -> dict[str, Any]:
    """The options of OpenVINO's ``torch.compile`` backend, its package imported first (which
    registers the backend): float32 inference precision (on a CPU with bf16 units OpenVINO
    would otherwise round the step to bf16, far past the 1e-4 the logits must keep) at torch's
    intra-op thread count (OpenVINO's own default is every core, which a shared machine's
    other jobs want)."""
    try:
        import openvino.torch  # noqa: F401  (registers the backend)
    except ImportError as error:
        raise ImportError(
            "generator.compile: openvino needs pip install chatemg[openvino]"
        ) from error
    config = {
        "INFERENCE_PRECISION_HINT": "f32",
        "INFERENCE_NUM_THREADS": str(torch.get_num_threads()),
    }
    return {"device": "CPU", "config": config}
