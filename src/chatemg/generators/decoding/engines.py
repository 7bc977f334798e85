"""``generator.compile``: its modes, and the one table of the engines that run the static step.

A mode is ``off`` (the eager step: neither the compiler nor an engine is imported), ``auto``
(:data:`AUTO_ENGINE` where a call generates enough to repay its compile) or the name of an
engine in :data:`ENGINES`, the only list of them: per engine, the package it needs and what
makes its step for one sampling call. Sampling asks :func:`step_engine` once per call and
decodes with the step that engine makes, so a new engine is one row here and the module that
runs it.

The engines run :func:`~chatemg.generators.decoding.static_decoder.static_step`: ``inductor``
compiles it with ``torch.compile`` (:func:`compiled_step`) and keeps what it compiled on disk
(:func:`compile_cache_dir`), so a machine pays the full compile once and later processes only
load it; ``openvino`` compiles the same graphs with OpenVINO's backend
(:mod:`~chatemg.generators.decoding.openvino_engine`); ``onnxruntime`` runs an export of it
(:mod:`~chatemg.generators.decoding.onnx_engine`). The last two are optional extras, imported
only when a call names them, and slower than inductor on the CPUs measured
(benchmarks/generation.md): ``auto`` never picks them.
"""

from __future__ import annotations

import importlib.util
import os
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Literal

import torch

from chatemg.generators.decoding import openvino_engine, static_decoder
from chatemg.generators.decoding.decoder import RotationDecoder
from chatemg.generators.decoding.onnx_engine import OnnxStep
from chatemg.generators.networks.model import TwoBranchBackbone

EngineName = Literal["inductor", "openvino", "onnxruntime"]
CompileMode = Literal["auto", "off", EngineName]

#: One decoding step: ``(tokens, previous, t, prefix, suffix) -> outputs``, as
#: :meth:`~chatemg.generators.decoding.decoder.RotationDecoder.step`; an engine makes one.
Step = Callable[[torch.Tensor, torch.Tensor, int, torch.Tensor, torch.Tensor], torch.Tensor]


@dataclass(frozen=True)
class Engine:
    """An engine of the static step: the package it needs, what makes its :data:`Step` for
    one sampling call (the model, its decoder, the call's length) and whether it runs on a
    CPU only."""

    package: str
    make_step: Callable[[TwoBranchBackbone, RotationDecoder, int], Step]
    cpu_only: bool = False

    def installed(self) -> bool:
        """Whether the package is importable, found without importing it (an engine's import
        costs seconds and, for openvino, starts its telemetry)."""
        return importlib.util.find_spec(self.package) is not None


def compile_cache_dir() -> Path:
    """Where inductor keeps its compiled kernels: ``inductor/`` under ``$CHATEMG_CACHE``, else
    ``$XDG_CACHE_HOME/chatemg``, else ``~/.cache/chatemg``: per user and kept across jobs,
    instead of torch's default under ``/tmp``, which a reboot or a tmp cleaner empties."""
    root = os.environ.get("CHATEMG_CACHE")
    if root is None:
        xdg = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
        root = str(Path(xdg) / "chatemg")
    return Path(root) / "inductor"


@cache
def compiled_step() -> Callable[..., torch.Tensor]:
    """The static step through inductor, made once per process. Inductor's disk cache is
    pointed at :func:`compile_cache_dir` first, unless ``TORCHINDUCTOR_CACHE_DIR`` already
    names one."""
    os.environ.setdefault("TORCHINDUCTOR_CACHE_DIR", str(compile_cache_dir()))
    return static_decoder.compile_static_step("inductor")


@cache
def openvino_step() -> Callable[..., torch.Tensor]:
    """The static step through OpenVINO's backend, made once per process."""
    return static_decoder.compile_static_step("openvino", openvino_engine.backend_options())


def _dynamo_step(
    compiled: Callable[..., torch.Tensor], decoder: RotationDecoder, length: int
) -> Step:
    """A step compiled by ``torch.compile`` as a :data:`Step`: position ``t`` passed as a 0-d
    tensor and the suffix as the block of it written so far, so that steps differ in their
    graph only from block to block."""
    positions = torch.arange(length, device=decoder.table.device)

    def step(
        tokens: torch.Tensor, previous: torch.Tensor, t: int, prefix: torch.Tensor,
        suffix: torch.Tensor,
    ) -> torch.Tensor:  # fmt: skip
        window = static_decoder.suffix_window(suffix, t - prefix.size(-2))
        return compiled(decoder, tokens, previous, positions[t], prefix, window)

    return step


# the makers of the steps that torch.compile compiles take the model through its decoder
def _inductor(model: TwoBranchBackbone, decoder: RotationDecoder, length: int) -> Step:
    return _dynamo_step(compiled_step(), decoder, length)


def _openvino(model: TwoBranchBackbone, decoder: RotationDecoder, length: int) -> Step:
    return _dynamo_step(openvino_step(), decoder, length)


ENGINES: dict[EngineName, Engine] = {
    "inductor": Engine("torch", _inductor),
    # OpenVINO's GPU plugin is for Intel GPUs, not CUDA
    "openvino": Engine("openvino", _openvino, cpu_only=True),
    "onnxruntime": Engine("onnxruntime", OnnxStep),
}
COMPILE_MODES: tuple[CompileMode, ...] = ("auto", "off", *ENGINES)

#: What ``auto`` compiles with: the fastest engine measured (benchmarks/generation.md), and
#: torch's own, so no extra to install.
AUTO_ENGINE: EngineName = "inductor"

#: ``auto`` compiles when a call generates at least this many (sample, step) pairs. Measured
#: on 2 cores (benchmarks/generation.md, the ``chatemg`` preset, 106 new steps a window): the
#: compiled step saves ~10 ms a window (27.6 against 21.6 windows/s); its compile costs ~31 s
#: with an empty disk cache and ~3 s with a warm one (plus a few seconds of inductor's start
#: in a fresh process). 50 000 is ~470 windows: a warm compile is repaid, a cold one is not
#: until ~3000 windows, which a session's adaptation (3000 windows) just reaches
#: (benchmarks/session.md: 147 s cold, 118 s warm, against 144 s eager); a test or a quick
#: look stays eager.
AUTO_MIN_STEPS = 50_000


def compile_mode(value: str | bool) -> CompileMode:
    """``value`` as a compile mode, else a one-line ValueError naming the modes. YAML 1.1 reads
    an unquoted ``off`` as False, so ``generator.compile: off`` arrives as False and means
    ``off``; an unquoted ``on`` arrives as True, which names no mode."""
    mode = "off" if value is False else value
    if mode not in COMPILE_MODES:
        hint = " (YAML reads an unquoted on or yes as true)" if value is True else ""
        modes = ", ".join(COMPILE_MODES)
        raise ValueError(f"compile {value!r}{hint} is not a mode; give one of {modes}")
    return mode


def step_engine(
    mode: CompileMode | bool, generated_steps: int, device: torch.device
) -> Engine | None:
    """The engine that runs the static step of a sampling call that generates
    ``generated_steps`` (sample, step) pairs on ``device``, or None for the eager step.
    ``auto`` needs a call large enough (:data:`AUTO_MIN_STEPS`) and, on CPU, a C++ compiler
    (inductor emits C++ there): otherwise the eager step runs."""
    mode = compile_mode(mode)
    if mode == "auto":
        has_cxx = any(shutil.which(c) for c in (os.environ.get("CXX") or "c++", "g++", "clang++"))
        repays = generated_steps >= AUTO_MIN_STEPS and (device.type != "cpu" or has_cxx)
        mode = AUTO_ENGINE if repays else "off"
    if mode == "off":
        return None
    engine = ENGINES[mode]
    if engine.cpu_only and device.type != "cpu":
        raise ValueError(f"compile {mode} runs the step on CPU only, not on {device.type}")
    return engine
