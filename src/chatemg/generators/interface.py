"""The one interface the benchmark uses for every way of making synthetic windows.

The paper's protocol prompts a generator with the first ``prompt_length`` steps of real support
windows and keeps those steps real in the synthetic window. Model-based generators (ChatEMG, the
variational alternative) need only the prompt; classic augmentations (jitter, warps) transform
the rest of the same real window. Both fit one call: :meth:`IntentGenerator.complete` takes real
windows and returns windows whose first ``prompt_length`` steps are untouched and whose remaining
steps are synthetic. A model-based generator never reads past the prompt (tests check this).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from chatemg.recording import N_CHANNELS, VALUE_MAX

if TYPE_CHECKING:  # the training module pulls in Lightning; the interface needs only the type
    from chatemg.generators.networks.recipe import TrainResult


class IntentGenerator(ABC):
    """Makes synthetic windows of one intent (the paper trains one model per intent)."""

    #: Whether :meth:`complete` reads the windows past the prompt (augmentations do): the
    #: benchmark then feeds it windows whose label describes that real continuation.
    reads_continuation: bool = False

    #: Completions :func:`chatemg.synthesis.synthesize` asks for per drawn prompt. Model-based
    #: generators complete one prompt many times for little more than once (its keys and
    #: values are computed and read once for all), so they ask for more; 1 keeps every
    #: synthetic window's source an independent draw.
    completions_per_prompt: int = 1

    @abstractmethod
    def fit(
        self,
        chunks: Sequence[np.ndarray],
        seed: int,
        logger: Any = False,
        checkpoint_dir: Path | None = None,
    ) -> None:
        """Learn from single-intent chunks ``(n_i >= window + 1, 8)`` of training recordings.

        ``logger`` is a Lightning logger for generators trained with Lightning (their curves
        then land in the benchmark's MLflow run); ``checkpoint_dir`` keeps their training
        checkpoints so that an interrupted fit resumes. Others ignore both.
        """

    @abstractmethod
    def complete(self, windows: np.ndarray, prompt_length: int, seed: int) -> np.ndarray:
        """Windows ``(N, L, 8)`` whose first ``prompt_length`` steps equal the input's."""

    def complete_grouped(
        self, windows: np.ndarray, prompt_length: int, seed: int, n_per_window: int
    ) -> np.ndarray:
        """``n_per_window`` completions of each window, window-major (window ``i``'s are rows
        ``i * n_per_window ..``): :meth:`complete` on the repeated windows, which a generator
        may compute faster but must not change."""
        return self.complete(np.repeat(windows, n_per_window, axis=0), prompt_length, seed)

    def sampling_settings(self) -> dict[str, Any]:
        """What changes :meth:`complete`'s output besides the weights, prompts and seed.

        Stored synthetic windows are keyed by it: a temperature ablation reuses the trained
        weights, never the windows another temperature drew.
        """
        return {}

    def context_length(self) -> int | None:
        """The most steps the generator conditions on at once (a model's ``block_size``), or
        None when it has no such limit (an augmentation transforms a whole window).

        The teacher-forced NLL is computed on windows of ``context_length() + 1`` steps.
        """
        return None

    def nll(self, windows: np.ndarray) -> float | None:
        """Teacher-forced negative log-likelihood (nats per predicted value) of real windows
        ``(N, L <= context_length() + 1, 8)``, or None: this generator has no likelihood.

        Comparable with :meth:`~chatemg.generators.scoring.scores.StepChangeFloor.nll` on the same
        windows, which is why only a generator with a categorical likelihood over the
        envelope's integers answers.
        """
        return None

    def training_result(self) -> TrainResult | None:
        """What the last :meth:`fit` (or the loaded model's) training left - its validation
        curve, which the benchmark draws - or None for a generator that does not train."""
        return None


class UntrainedGenerator(IntentGenerator):
    """A generator with nothing to learn (persistence, the augmentations): its fit only checks
    that the intent has training chunks, as every generator of a fold needs."""

    def fit(
        self,
        chunks: Sequence[np.ndarray],
        seed: int,
        logger: Any = False,
        checkpoint_dir: Path | None = None,
    ) -> None:
        require_chunks(self, chunks)


class TrainedGenerator(IntentGenerator):
    """A generator with learned weights, which the reuse store saves and loads."""

    @abstractmethod
    def settings(self) -> dict[str, Any]:
        """Everything that determines the trained weights besides data and seed."""

    @abstractmethod
    def save(self, directory: Path) -> None:
        """Write the trained state into an existing ``directory``."""

    @abstractmethod
    def load(self, directory: Path) -> None:
        """Restore the state :meth:`save` wrote."""


def require_chunks(generator: IntentGenerator, chunks: Sequence[np.ndarray]) -> None:
    """Refuse to fit on no chunks: a fold without the intent's runs has nothing to generate."""
    if not chunks:
        raise ValueError(f"{type(generator).__name__} needs the intent's training chunks")


def check_windows(windows: np.ndarray, prompt_length: int) -> np.ndarray:
    """Validate the arguments of :meth:`IntentGenerator.complete`; returns int64 windows."""
    windows = np.asarray(windows)
    if windows.ndim != 3 or windows.shape[2] != N_CHANNELS:
        raise ValueError(f"windows must be (N, L, {N_CHANNELS}), got {windows.shape}")
    if not 0 < prompt_length < windows.shape[1]:
        raise ValueError(
            f"prompt length {prompt_length} must lie between 1 and the window length"
            f" {windows.shape[1]} (exclusive)"
        )
    return windows.astype(np.int64)


def to_envelope(values: np.ndarray) -> np.ndarray:
    """Round and clip to the envelope's integers ``0..999`` (int16)."""
    return np.clip(np.rint(values), 0, VALUE_MAX).astype(np.int16)
