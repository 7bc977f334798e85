"""The decoder's step at fixed shapes, so that ``torch.compile`` compiles it once per chunk.

The eager step (:meth:`~chatemg.generators.decoder.RotationDecoder.step`) attends to a slice of
the generated positions that grows by one every step, and reads its position embedding with a
Python int: a compiler sees a new graph at every step and recompiles for every step index
(what the sampling issue's profile found). Here, as in PyTorch's gpt-fast and Hugging Face's
static key-value cache, the step takes its position as a 0-d tensor, writes its keys and
values into the suffix (preallocated at full capacity, every completion position) with
``index_copy_`` at that position, and attends to the whole suffix under a mask of the
positions written so far. Every step of a chunk then has the same shapes and the same graph;
the prompt's shared keys are as in the eager step. The pass itself is the decoder's own
(:meth:`~chatemg.generators.decoder.RotationDecoder.decode`): only the own-position attention
differs.

The masked positions are multiplied by exact zeros, so the static step equals the eager one up
to float rounding (the sums run over other lengths and in another kernel), not bit for bit;
unwritten positions are zeros (:func:`new_static_suffix`), since a zero weight times a NaN left
in uninitialised memory would still be NaN.

:func:`compiled_step` is that step compiled (inductor, ``dynamic=False``). The
compiled function takes the decoder as an argument and reads its weights as graph inputs, so
one compile serves every model of one config at one chunk shape. ``generator.compile`` picks
(:func:`use_compiler`): ``off`` never imports the compiler, ``on`` always compiles, ``auto``
compiles when the call generates enough steps to repay a compile (:data:`AUTO_MIN_STEPS`).
Inductor keeps what it compiled on disk (:func:`compile_cache_dir`), so a machine pays the
full compile once, and later processes only load it.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Callable
from functools import cache
from pathlib import Path
from typing import Literal

import torch

from chatemg.generators.decoder import RotationDecoder

CompileMode = Literal["auto", "on", "off"]
COMPILE_MODES: tuple[str, ...] = ("auto", "on", "off")

#: ``auto`` compiles when a call generates at least this many (sample, step) pairs. A cold
#: compile of the ``chatemg`` preset's step costs tens of seconds on 2 cores, a warm one (from
#: the disk cache) seconds; the eager step decodes ~20 windows of ~100 new steps per second
#: there (benchmarks/generation.md), so a compile that halves the step repays a warm compile
#: within a few hundred windows and a cold one within a few thousand. 50 000 is ~500 windows
#: of 106 new steps: a session's adaptation (1000 windows per intent) compiles, a test or a
#: quick look does not. A reasoned threshold, not a measured one: measure before moving it.
AUTO_MIN_STEPS = 50_000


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


def use_compiler(mode: CompileMode | bool, generated_steps: int, device: torch.device) -> bool:
    """Whether a sampling call that generates ``generated_steps`` (sample, step) pairs on
    ``device`` compiles its step. ``auto`` also needs a C++ compiler on CPU (inductor emits
    C++ there): without one the eager step is the only one that runs."""
    mode = compile_mode(mode)
    if mode != "auto":
        return mode == "on"
    has_cxx = any(shutil.which(c) for c in (os.environ.get("CXX") or "c++", "g++", "clang++"))
    return generated_steps >= AUTO_MIN_STEPS and (device.type != "cpu" or has_cxx)


def new_static_suffix(
    decoder: RotationDecoder,
    n_prompts: int,
    n_completions: int,
    positions: int,
    storage: torch.Tensor | None = None,
) -> torch.Tensor:
    """:meth:`~chatemg.generators.decoder.RotationDecoder.new_suffix`, zeroed: what the masked
    attention reads at positions not yet written must be finite."""
    return decoder.new_suffix(n_prompts, n_completions, positions, storage).zero_()


def attend_written(
    q: torch.Tensor, k: torch.Tensor, v: torch.Tensor, written: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """:func:`~chatemg.generators.attention.attend` over the positions where ``written`` (Lk,)
    is true, in plain ops (a compiler fuses the mask into the softmax): the others get a score
    of -inf, so an exact zero weight."""
    scores = torch.matmul(q, k.mT).masked_fill_(~written, float("-inf"))
    lse = scores.logsumexp(dim=-1)
    return torch.matmul(scores.sub_(lse[..., None]).exp_(), v), lse


def static_step(
    decoder: RotationDecoder,
    tokens: torch.Tensor,
    previous: torch.Tensor,
    t: torch.Tensor,
    prefix: torch.Tensor,
    suffix: torch.Tensor,
) -> torch.Tensor:
    """:meth:`~chatemg.generators.decoder.RotationDecoder.step` with the position ``t`` a 0-d
    int64 tensor and ``suffix`` a :func:`new_static_suffix` of full capacity: the same
    outputs, from shapes that do not change from step to step."""
    own = (t - prefix.size(-2)).view(1)  # this step's place among the generated positions
    written = torch.arange(suffix.size(-2), device=t.device) <= own  # (T,)

    def attend_own(
        kv_s: torch.Tensor, new: torch.Tensor, q: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        kv_s.index_copy_(3, own, new[:, :, :, None])  # kv_s (2, B, nh, T, hs)
        return attend_written(q, kv_s[0], kv_s[1], written)

    wpe = decoder.wpe.index_select(2, t.view(1))[:, :, 0]  # (2, 1, C), no int read off t
    return decoder.decode(tokens, previous, wpe, prefix, suffix, attend_own)


@cache
def compiled_step() -> Callable[..., torch.Tensor]:
    """:func:`static_step` through ``torch.compile``, made once per process: dynamo keeps
    one graph per chunk shape under it. Inductor's disk cache is pointed at
    :func:`compile_cache_dir` first, unless ``TORCHINDUCTOR_CACHE_DIR`` already names one."""
    os.environ.setdefault("TORCHINDUCTOR_CACHE_DIR", str(compile_cache_dir()))
    return torch.compile(static_step, backend="inductor", dynamic=False, fullgraph=True)
