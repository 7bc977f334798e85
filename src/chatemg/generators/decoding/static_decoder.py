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
  step ran far slower than the eager one. As separate inputs, inductor writes in place, as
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

:func:`compiled_step` is that step compiled (inductor, ``dynamic=False``). The compiled
function takes the decoder as an argument and reads its weights as graph inputs, so one
compile serves every model of one config at one chunk shape and block. ``generator.compile``
picks (:func:`step_engine`): ``off`` never imports the compiler, ``inductor`` (or ``on``, its
name from before there were other engines) always compiles, ``openvino`` and ``onnxruntime``
run the step on those engines (:mod:`~chatemg.generators.decoding.openvino_engine`,
:mod:`~chatemg.generators.decoding.onnx_engine`, optional extras, slower than inductor on the
CPUs measured: benchmarks/generation.md), ``auto`` compiles with inductor when the call generates
enough steps to repay a compile (:data:`AUTO_MIN_STEPS`). Inductor keeps what it compiled on
disk (:func:`compile_cache_dir`), so a machine pays the full compile once, and later processes
only load it.
"""

from __future__ import annotations

import importlib.util
import os
import shutil
from collections.abc import Callable, Sequence
from functools import cache
from pathlib import Path
from typing import Literal

import torch

from chatemg.generators.decoding.decoder import RotationDecoder

#: What runs the static step: torch.compile's inductor, or another engine (an optional extra).
Engine = Literal["inductor", "openvino", "onnxruntime"]
ENGINES: tuple[str, ...] = ("inductor", "openvino", "onnxruntime")
#: ``generator.compile``: an engine, ``off`` (the eager step), ``auto`` (inductor where a call
#: repays its compile) or ``on``, inductor's name from before there were other engines, kept
#: because configs and scripts say it.
CompileMode = Literal["auto", "on", "off", "inductor", "openvino", "onnxruntime"]
COMPILE_MODES: tuple[str, ...] = ("auto", "on", "off", *ENGINES)

#: ``auto`` compiles when a call generates at least this many (sample, step) pairs: ~470
#: windows of the ``chatemg`` preset (106 new steps a window). What the compiled step saves a
#: window, and what its compile costs with an empty and with a warm disk cache, are measured
#: in benchmarks/generation.md ("The compiled step"): at ~470 windows a warm compile is repaid;
#: a cold one only at about a session's 3000 windows, which the adaptation times with a cold
#: and a warm cache in benchmarks/session.md show. A test or a quick look stays eager.
AUTO_MIN_STEPS = 50_000

#: The step attends to the positions written so far rounded up to a multiple of this (at most
#: the capacity): one graph per block. Smaller blocks read fewer unwritten positions and
#: compile more graphs; at 32, the ``chatemg`` preset's 105 new positions take 4 graphs and
#: read ~1.3x the written positions on average, against 2x at full capacity.
CAPACITY_BLOCK = 32

#: Graphs dynamo keeps per compiled function before it falls back to the eager step: chunk
#: shapes x blocks, above dynamo's default of 8 (two chunk shapes of 4 blocks). In force only
#: while the compiled step runs (:func:`compiled_step`): the process's own setting stays.
RECOMPILE_LIMIT = 64


def compile_cache_dir() -> Path:
    """Where inductor keeps its compiled kernels: ``inductor/`` under ``$CHATEMG_CACHE``, else
    ``$XDG_CACHE_HOME/chatemg``, else ``~/.cache/chatemg``: per user and kept across jobs,
    instead of torch's default under ``/tmp``, which a reboot or a tmp cleaner empties."""
    root = os.environ.get("CHATEMG_CACHE")
    if root is None:
        xdg = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
        root = str(Path(xdg) / "chatemg")
    return Path(root) / "inductor"


def compile_mode(value: str | bool) -> CompileMode:
    """``value`` as a compile mode; YAML 1.1 reads an unquoted ``off`` / ``on`` as a boolean,
    so ``generator.compile: off`` arrives as False and means ``off``."""
    mode = {False: "off", True: "on"}.get(value, value) if isinstance(value, bool) else value
    if mode not in COMPILE_MODES:
        raise ValueError(f"compile must be one of {COMPILE_MODES}, got {value!r}")
    return mode


def step_engine(
    mode: CompileMode | bool, generated_steps: int, device: torch.device
) -> Engine | None:
    """The engine that runs the static step of a sampling call that generates
    ``generated_steps`` (sample, step) pairs on ``device``, or None for the eager step.
    ``auto`` picks inductor, the fastest engine measured (benchmarks/generation.md), and also
    needs a C++ compiler on CPU (inductor emits C++ there): without one the eager step runs."""
    mode = compile_mode(mode)
    if mode == "openvino" and device.type != "cpu":
        raise ValueError("compile openvino runs on CPU: OpenVINO's GPU plugin is for Intel GPUs")
    if mode in ENGINES:
        return mode
    if mode != "auto":
        return "inductor" if mode == "on" else None
    has_cxx = any(shutil.which(c) for c in (os.environ.get("CXX") or "c++", "g++", "clang++"))
    repays = generated_steps >= AUTO_MIN_STEPS and (device.type != "cpu" or has_cxx)
    return "inductor" if repays else None


def engine_installed(engine: Engine) -> bool:
    """Whether ``engine``'s package is importable, found without importing it (an engine's
    import costs seconds and, for openvino, starts its telemetry)."""
    package = {"inductor": "torch", "openvino": "openvino", "onnxruntime": "onnxruntime"}[engine]
    return importlib.util.find_spec(package) is not None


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


@cache
def compiled_step() -> Callable[..., torch.Tensor]:
    """:func:`static_step` through inductor (:func:`compile_static_step`), made once per
    process. Inductor's disk cache is pointed at :func:`compile_cache_dir` first, unless
    ``TORCHINDUCTOR_CACHE_DIR`` already names one."""
    os.environ.setdefault("TORCHINDUCTOR_CACHE_DIR", str(compile_cache_dir()))
    return compile_static_step("inductor")
