"""The static decoding step on ONNX Runtime (``generator.compile: onnxruntime``, ``[onnx]`` extra).

An ONNX graph cannot write into its inputs, so the step exported here
(:func:`functional_step`) is :func:`~chatemg.generators.decoding.static_decoder.static_step`
without the write: each layer attends to its cache's positions written before this step
(masked, :func:`~chatemg.generators.decoding.static_decoder.attend_written`) and to this step's
own key apart, merges the two by their log-sum-exps, and returns this step's keys and values
(one row per layer, (2, B, nh, hs)) beside the outputs; :class:`OnnxStep` writes those rows
into the cache: on the ``chatemg`` preset at 8 x 16 completions a chunk, 1 MB a layer and
step, against the 440 MB of the whole cache that a graph returning its updated inputs would
copy.

The graph reads each layer's cache at full capacity, not up to a block as inductor's does: ONNX
Runtime takes contiguous buffers, and a block of the positions axis is not one. So it reads
about 2x the written positions on average (inductor's blocks, ~1.3x). The prompt attention and
the token sums are the decoder's portable ones (the exporter cannot lower PyTorch's fused CPU
attention kernel, and lowers ``embedding_bag`` to a loop over the rows); the weights are the
graph's constants: one export (``torch.onnx.export``, the dynamo exporter, which needs
``onnxscript``) per model and chunk shape, kept while the model's weights stay as they are.

Measured on the ``chatemg`` preset (benchmarks/generation.md): 0.45x inductor's windows per
second, slower than the eager step too, so ``auto`` does not pick it; ONNX Runtime's log-sum-exp
kernel is 30% of its step. The packages are imported only when this engine runs.
"""

from __future__ import annotations

import weakref
from typing import Any

import numpy as np
import torch

from chatemg.generators.decoding.attention import merge
from chatemg.generators.decoding.decoder import RotationDecoder
from chatemg.generators.decoding.static_decoder import attend_written, position_embedding
from chatemg.generators.networks.model import TwoBranchBackbone


def functional_step(
    decoder: RotationDecoder,
    tokens: torch.Tensor,
    previous: torch.Tensor,
    t: torch.Tensor,
    *caches: torch.Tensor,
) -> tuple[torch.Tensor, ...]:
    """:func:`~chatemg.generators.decoding.static_decoder.static_step` at full capacity that
    writes nothing: ``(outputs, *new)``, ``new`` each layer's keys and values at ``t``
    (2, B, nh, hs), for the caller to store at ``t``'s place in the suffix. ``caches``: keys,
    values, keys, ... of the prefix's layers, then the suffix's, each its own input (one
    tensor split into keys and values would be a copy of it in ONNX Runtime, which has no
    views: a third of the step's time, measured)."""
    pairs = list(zip(caches[0::2], caches[1::2], strict=True))  # (keys, values) per layer
    prefix, suffix = pairs[: len(decoder.blocks)], pairs[len(decoder.blocks) :]
    own = (t - prefix[0][0].size(-2)).view(1)
    before = torch.arange(suffix[0][0].size(-2), device=t.device) < own  # written before t
    new_rows = []

    def attend_own(
        kv_s: torch.Tensor, new: torch.Tensor, q: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        new_rows.append(new)
        y, lse = attend_written(q, kv_s[0], kv_s[1], before)  # (B, nh, 1, hs), (B, nh, 1)
        lse_new = (q[:, :, 0] * new[0]).sum(-1, keepdim=True)  # this step's own score
        return merge(y, lse, new[1][:, :, None], lse_new), torch.logaddexp(lse, lse_new)

    wpe = position_embedding(decoder, t)
    outputs = decoder.decode(tokens, previous, wpe, prefix, suffix, attend_own, portable=True)
    return (outputs, *new_rows)


class _Exported(torch.nn.Module):
    """:func:`functional_step` of one decoder as a module, the form the exporter takes."""

    def __init__(self, decoder: RotationDecoder) -> None:
        super().__init__()
        self.decoder = decoder

    def forward(self, *args: torch.Tensor) -> tuple[torch.Tensor, ...]:
        return functional_step(self.decoder, *args)


def _session(decoder: RotationDecoder, args: tuple[torch.Tensor, ...]) -> Any:
    """An ``InferenceSession`` of :func:`functional_step` exported at ``args``' shapes, on the
    CUDA provider where the tensors are on a GPU (``onnxruntime-gpu``), at torch's intra-op
    thread count (ONNX Runtime's default is every core)."""
    try:
        import onnxruntime
    except ImportError as error:
        raise ImportError(
            "generator.compile: onnxruntime needs pip install chatemg[onnx]"
        ) from error
    with torch.inference_mode(False), torch.no_grad():
        program = torch.onnx.export(_Exported(decoder).eval(), args, dynamo=True, verbose=False)
    options = onnxruntime.SessionOptions()
    options.intra_op_num_threads = torch.get_num_threads()
    options.log_severity_level = 3  # the exporter leaves an unused constant it warns about
    providers = ["CPUExecutionProvider"]
    if args[0].is_cuda:  # the caches stay where they are: the graph must run on the GPU
        if "CUDAExecutionProvider" not in onnxruntime.get_available_providers():
            raise RuntimeError("compile onnxruntime on a GPU needs pip install onnxruntime-gpu")
        providers = ["CUDAExecutionProvider"]
    return onnxruntime.InferenceSession(
        program.model_proto.SerializeToString(), options, providers=providers
    )


def _bind(binding: Any, name: str, tensor: torch.Tensor, output: bool = False) -> None:
    """Hand ONNX Runtime ``tensor``'s own memory as the input or output ``name``: no copy."""
    device = "cuda" if tensor.is_cuda else "cpu"
    dtype = {torch.float32: np.float32, torch.int64: np.int64}[tensor.dtype]
    bind = binding.bind_output if output else binding.bind_input
    bind(name, device, tensor.device.index or 0, dtype, tuple(tensor.shape), tensor.data_ptr())


#: Sessions per model (weights fingerprint and shapes -> session), dropped with the model.
_SESSIONS: weakref.WeakKeyDictionary[TwoBranchBackbone, dict[tuple, Any]] = (
    weakref.WeakKeyDictionary()
)


class OnnxStep:
    """The decoding step (:data:`~chatemg.generators.decoding.engines.Step`) of one
    model on ONNX Runtime, with IOBinding: the caches are read where they lie and the outputs
    written into tensors allocated here, so nothing is copied through numpy."""

    def __init__(self, model: TwoBranchBackbone, decoder: RotationDecoder, length: int) -> None:
        self.model, self.decoder = model, decoder
        self.positions = torch.arange(length, device=decoder.table.device)
        # once per sampling call, not per step: the weights do not change while one decodes
        self.fingerprint = self._fingerprint()

    def _fingerprint(self) -> tuple[tuple[int, int], ...]:
        """Where the model's weights are and how often they were written (torch's version
        counter, which every in-place write bumps): a trained or reloaded model gets a new
        export, the same model in a later call the same one."""
        return tuple((p.data_ptr(), p._version) for p in self.model.parameters())

    def __call__(
        self, tokens: torch.Tensor, previous: torch.Tensor, t: int, prefix: torch.Tensor,
        suffix: torch.Tensor,
    ) -> torch.Tensor:  # fmt: skip
        caches = [kv for layer in (*prefix, *suffix) for kv in layer]  # each contiguous
        args = (tokens.contiguous(), previous.contiguous(), self.positions[t], *caches)
        sessions, fingerprint = _SESSIONS.setdefault(self.model, {}), self.fingerprint
        key = (fingerprint, *(tuple(a.shape) for a in args))
        if key not in sessions:
            for stale in [k for k in sessions if k[0] != fingerprint]:
                del sessions[stale]  # older weights' sessions serve no later call
            sessions[key] = _session(self.decoder, args)
        session = sessions[key]
        binding = session.io_binding()
        for meta, arg in zip(session.get_inputs(), args, strict=True):
            _bind(binding, meta.name, arg)
        rows, C = tokens.numel(), self.decoder.config.n_embd
        nh = self.decoder.n_head
        outputs = prefix.new_empty((rows, self.decoder.n_outputs))
        new = prefix.new_empty((suffix.size(0), 2, suffix.size(2), nh, C // nh))
        names = [meta.name for meta in session.get_outputs()]
        _bind(binding, names[0], outputs, output=True)
        for name, rows_of_layer in zip(names[1:], new, strict=True):
            _bind(binding, name, rows_of_layer, output=True)
        if tokens.is_cuda:  # ONNX Runtime runs on a stream of its own
            torch.cuda.synchronize(tokens.device)
        session.run_with_iobinding(binding)
        binding.synchronize_outputs()
        suffix[:, :, :, :, t - prefix.size(-2)] = new  # this step's keys and values, stored
        return outputs
