"""The decoder's step at fixed shapes, so that ``torch.compile`` compiles it a few times per chunk.

The eager step (:meth:`~chatemg.generators.decoding.decoder.RotationDecoder.step`) attends to a
slice of the generated positions that grows by one every step, and reads its position embedding with
a Python int: a compiler sees a new graph at every step and recompiles for every step index
(what the sampling issue's profile found). Here, as in PyTorch's gpt-fast and Hugging Face's
static key-value cache, the step takes its position as a 0-d tensor, writes its keys and
values into the suffix (preallocated at full capacity, every completion position) at that
position, and attends under a mask of the positions written so far. The pass itself is the
decoder's own (:meth:`~chatemg.generators.decoding.decoder.RotationDecoder.decode`): only the
own-position attention differs.

Two things decide whether the compiled step is fast, both measured on the ``chatemg`` preset
at 8 prompts x 16 completions (benchmarks/generation.md):

- **Each layer's cache is its own graph input** (:func:`suffix_window`). Handed the suffix as
  one tensor, the graph writes into a per-layer view of an input, which AOTAutograd
  functionalizes into a copy of the whole cache per layer and step (440 MB here): the compiled
  step ran 10x slower than the eager one. As separate inputs, inductor writes in place, as
  gpt-fast's per-layer caches do.
- **The step attends to the written positions rounded up to a block** (:data:`CAPACITY_BLOCK`),
  not to the full capacity: reading every position of the cache from the first step on
  doubles the bytes the step moves on average, and those bytes are most of its time. A
  graph per block (4 for 105 new positions) is the price, paid once per machine with the disk
  cache.

The masked positions get exact zero weights, so the static step equals the eager one up to
float rounding (the sums run over other lengths and in another kernel), not bit for bit;
unwritten positions are zeros (:func:`new_static_suffix`), since a zero weight times a NaN left
in uninitialised memory would still be NaN.

:func:`compile_static_step` is that step through ``torch.compile`` (``dynamic=False``). The
compiled function takes the decoder as an argument and reads its weights as graph inputs, so one
compile serves every model of one config at one chunk shape and block. Which engine compiles or
runs it is ``generator.compile``'s choice (:mod:`~chatemg.generators.decoding.engines`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import torch

from chatemg.generators.decoding.decoder import RotationDecoder

#: The step attends to the positions written so far rounded up to a multiple of this (at most
#: the capacity): one graph per block. Smaller blocks read fewer unwritten positions and
#: compile more graphs; at 32, the ``chatemg`` preset's 105 new positions take 4 graphs and
#: read ~1.3x the written positions on average, against 2x at full capacity.
CAPACITY_BLOCK = 32

#: Graphs dynamo keeps per compiled function before it falls back to the eager step: chunk
#: shapes x blocks, above dynamo's default of 8 (two chunk shapes of 4 blocks). In force only
#: while the compiled step runs (:func:`compile_static_step`): the process's own setting stays.
RECOMPILE_LIMIT = 64


def new_static_suffix(
    decoder: RotationDecoder,
    n_prompts: int,
    n_completions: int,
    positions: int,
    storage: torch.Tensor | None = None,
) -> torch.Tensor:
    """:meth:`~chatemg.generators.decoding.decoder.RotationDecoder.new_suffix`, zeroed: what the
    masked attention reads at positions not yet written must be finite."""
    return decoder.new_suffix(n_prompts, n_completions, positions, storage).zero_()


def suffix_window(suffix: torch.Tensor, own: int) -> tuple[torch.Tensor, ...]:
    """What :func:`static_step` attends to at the generated position ``own``: per layer, the
    first positions of ``suffix`` (:func:`new_static_suffix`, (n_layer, 2, rows, n_head,
    positions, hs)) up to ``own`` rounded up to :data:`CAPACITY_BLOCK`, as views, one graph
    input per layer (so that a compiled step writes into them in place)."""
    capacity = min(suffix.size(-2), -(-(own + 1) // CAPACITY_BLOCK) * CAPACITY_BLOCK)
    return tuple(layer[..., :capacity, :] for layer in suffix.unbind(0))


#: The score a masked position gets: exp of it minus any finite log-sum-exp is exactly zero, and,
#: unlike -inf, it leaves a row with no position written finite (a zero output, a log-sum-exp
#: of about -1e30 that :func:`~chatemg.generators.decoding.attention.merge` weighs at zero), which
#: the ONNX step needs (it attends to its own new key apart, :mod:`.onnx_engine`).
MASKED_SCORE = -1e30


def attend_written(
    q: torch.Tensor, k: torch.Tensor, v: torch.Tensor, written: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """:func:`~chatemg.generators.decoding.attention.attend` over the positions where ``written``
    (Lk,) is true, in plain ops (a compiler fuses the mask into the softmax): the others get
    :data:`MASKED_SCORE`, so an exact zero weight."""
    scores = torch.matmul(q, k.mT).masked_fill_(~written, MASKED_SCORE)
    lse = scores.logsumexp(dim=-1)
    return torch.matmul(scores.sub_(lse[..., None]).exp_(), v), lse


def static_step(
    decoder: RotationDecoder,
    tokens: torch.Tensor,
    previous: torch.Tensor,
    t: torch.Tensor,
    prefix: torch.Tensor,
    suffix: Sequence[torch.Tensor],
) -> torch.Tensor:
    """:meth:`~chatemg.generators.decoding.decoder.RotationDecoder.step` with the position ``t`` a
    0-d int64 tensor and ``suffix`` the :func:`suffix_window` at ``t`` of a
    :func:`new_static_suffix`: the same outputs, from shapes that change once per block."""
    own = (t - prefix.size(-2)).view(1)  # this step's place among the generated positions
    written = torch.arange(suffix[0].size(-2), device=t.device) <= own  # (capacity,)

    def attend_own(
        kv_s: torch.Tensor, new: torch.Tensor, q: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        kv_s[:, :, :, own] = new[:, :, :, None]  # kv_s (2, B, nh, capacity, hs); an index_put_,
        # which inductor writes in place (an index_copy_ it copies)
        return attend_written(q, kv_s[0], kv_s[1], written)

    return decoder.decode(
        tokens, previous, position_embedding(decoder, t), prefix, suffix, attend_own
    )


def position_embedding(decoder: RotationDecoder, t: torch.Tensor) -> torch.Tensor:
    """Both branches' position embeddings (2, 1, C) at the 0-d position ``t``, read with a
    tensor index: no Python int is read off ``t``, so a graph does not depend on its value."""
    return decoder.wpe.index_select(2, t.view(1))[:, :, 0]


def compile_static_step(backend: str, options: dict[str, object] | None = None) -> Callable:
    """:func:`static_step` through ``torch.compile`` with ``backend``: dynamo keeps one graph
    per chunk shape and block under it, up to :data:`RECOMPILE_LIMIT` (or the process's own
    limit where higher), a limit patched into dynamo's config for the calls of this function
    only, so that other compiled code in the process keeps its own."""
    import torch._dynamo.config  # here, not at the top: compile off imports no compiler

    config = torch._dynamo.config
    compiled = torch.compile(
        static_step, backend=backend, dynamic=False, fullgraph=True, options=options
    )
    return config.patch(recompile_limit=max(config.recompile_limit, RECOMPILE_LIMIT))(compiled)
