"""A generator's training recipe and data, apart from the Lightning loop that runs them.

:class:`TrainConfig` (every knob of a run, which the generator configs instantiate),
:class:`IntentChunks` (the chunks of several intents an intent-conditioned model trains on),
the split of chunks into training and validation, the learning-rate schedule and
:class:`TrainResult`. They are here, not in :mod:`chatemg.generators.networks.training`,
because sampling, loading and scoring a generator read them too, and importing Lightning
(seconds, with torchmetrics) is a cost only training should pay: a process that samples a stored
generator (``chatemg-adapt``, the compiled decoder's probe) never imports it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from chatemg.recording import N_CHANNELS


@dataclass(frozen=True)
class TrainConfig:
    """Every knob of a generator's training run.

    Optimiser values are the reference code's; the step budget and validation cadence are
    sized for the CPU generator (``conf/generator/chatemg.yaml``); the paper-size config
    raises them.
    """

    max_steps: int = 600
    batch_size: int = 64
    lr: float = 1e-3
    min_lr: float = 1e-4
    warmup_steps: int = 50
    # when set, the warmup is this fraction of max_steps (warmup_steps is then ignored), so a
    # budget that cuts max_steps does not leave most of its steps warming up
    warmup_fraction: float | None = None
    weight_decay: float = 0.1
    betas: tuple[float, float] = (0.9, 0.99)
    grad_clip: float = 1.0
    val_fraction: float = 0.2
    train_stride: int = 1
    val_stride: int = 32
    val_every_steps: int = 100
    val_batches: int = 20
    patience: int = 3
    rotations: int = N_CHANNELS
    flip: bool = False
    accelerator: str = "cpu"
    devices: int | str = 1
    strategy: str = "auto"
    precision: str = "32-true"
    progress_bar: bool = True
    extra_trainer_args: dict[str, Any] = field(default_factory=dict)
    # the optimiser steps at which the raw weights are kept besides the best ones (0: the
    # initialised network, before any step): one run's points of a dose-response, each a
    # model of its own (ChatEMGGenerator.snapshot)
    snapshot_steps: tuple[int, ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "betas", tuple(self.betas))  # configs deliver lists
        object.__setattr__(self, "snapshot_steps", tuple(sorted(set(self.snapshot_steps))))
        if self.warmup_fraction is not None and not 0 <= self.warmup_fraction < 1:
            raise ValueError(f"warmup_fraction must lie in [0, 1), got {self.warmup_fraction}")
        outside = [s for s in self.snapshot_steps if not 0 <= s <= self.max_steps]
        if outside:
            raise ValueError(f"snapshot_steps {outside} lie outside 0..max_steps={self.max_steps}")

    @property
    def warmup(self) -> int:
        """Warmup steps: ``warmup_fraction`` of ``max_steps`` when set, else ``warmup_steps``."""
        if self.warmup_fraction is None:
            return self.warmup_steps
        return max(1, round(self.warmup_fraction * self.max_steps))


class IntentChunks(Sequence[np.ndarray]):
    """Chunks of several intents, pooled in intent order, each with its intent's index: what
    one intent-conditioned model trains on.

    As a sequence it is the pooled chunks, so whatever reads a model's training chunks (the
    step prior's start, the validation floor) reads every intent's; :attr:`intents` holds the
    intent index of each chunk, the row of the model's intent embedding.
    """

    def __init__(self, by_intent: Mapping[int, Sequence[np.ndarray]]) -> None:
        self.chunks = [chunk for chunks in by_intent.values() for chunk in chunks]
        self.intents = [int(i) for i, chunks in by_intent.items() for _ in chunks]

    def __len__(self) -> int:
        return len(self.chunks)

    def __getitem__(self, index: int | slice) -> Any:
        return self.chunks[index]  # a chunk, or a list of them for a slice, as a list's

    def by_intent(self) -> dict[int, list[np.ndarray]]:
        """The chunks grouped by intent index, in their order."""
        groups: dict[int, list[np.ndarray]] = {}
        for intent, chunk in zip(self.intents, self.chunks, strict=True):
            groups.setdefault(intent, []).append(chunk)
        return groups


def split_by_chunk(
    chunks: Sequence[np.ndarray], val_fraction: float, seed: int
) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Whole chunks to training and validation (at least one each when there are two)."""
    if not chunks:
        raise ValueError("no training chunks: the selection has no single-intent run long enough")
    order = np.random.default_rng(seed).permutation(len(chunks))
    n_val = min(len(chunks) - 1, max(1, round(val_fraction * len(chunks)))) if val_fraction else 0
    return [chunks[i] for i in order[n_val:]], [chunks[i] for i in order[:n_val]]


def split_by_intent(
    chunks: IntentChunks, val_fraction: float, seed: int
) -> tuple[IntentChunks, IntentChunks]:
    """:func:`split_by_chunk` within each intent, with the same seed: the validation chunks are
    those the intents' own models would hold out, and every intent trains and validates."""
    parts = {i: split_by_chunk(c, val_fraction, seed) for i, c in chunks.by_intent().items()}
    train = IntentChunks({i: part[0] for i, part in parts.items()})
    return train, IntentChunks({i: part[1] for i, part in parts.items()})


def lr_factor(step: int, config: TrainConfig) -> float:
    """Linear warmup to ``lr``, then cosine decay to ``min_lr`` at ``max_steps``."""
    warmup = config.warmup
    if step < warmup:
        return (step + 1) / warmup
    progress = min(1.0, (step - warmup) / max(1, config.max_steps - warmup))
    floor = config.min_lr / config.lr
    return floor + (1 - floor) * 0.5 * (1 + math.cos(math.pi * progress))


@dataclass(frozen=True)
class TrainResult:
    """What a training run leaves: its best validation loss and the loss history."""

    best_val_loss: float | None
    val_losses: tuple[float, ...]
    steps: int
    resumed_from_step: int | None = None  # where an interrupted run was picked up, if it was
    # the step-change floor (chatemg.generators.scoring.scores) fitted on the training split and
    # scored on the validation chunks: the line a validation curve must go below
    val_floor: float | None = None
    val_every_steps: int | None = None  # the steps between the validation losses
