"""Training a generator on single-intent chunks with Lightning.

Windows of ``block_size + 1`` samples are cut from the chunks (input = the first
``block_size`` steps of all channels, target = channel 0 one step ahead) and augmented with
the channel rotations (electrode-rotation invariance) and optionally the channel-order flip
(handedness), as the reference code does. The validation split is **by chunk**: the
reference's random split over overlapping windows lets validation windows share 255 of 256
steps with training windows, so its validation loss cannot tell when to stop. Optimisation
follows the reference (AdamW, decay on >= 2-D weights only, linear warmup then cosine decay to
``min_lr``, gradient clipping), with early stopping on validation loss and only the best
checkpoint kept.

An intent-conditioned model (``ChatEMGConfig.n_intents``) trains on :class:`IntentChunks`, the
chunks of several intents each with its intent: every batch then carries the windows' intents
as a third tensor, passed to the model's forward as ``intent``, and each intent's chunks are
split on their own, as that intent's model would split them. Unlabelled chunks take exactly the
path they always took (the same windows, batches and random draws).
"""

from __future__ import annotations

import math
import tempfile
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import lightning as L
import numpy as np
import torch
from lightning.pytorch.callbacks import ModelCheckpoint
from torch import nn
from torch.utils.data import DataLoader, Dataset

from chatemg.generators.networks.channels import rotation_orders
from chatemg.generators.scoring.scores import step_change_floor
from chatemg.lightning_support import early_stopping_trainer, quiet_lightning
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


class ChunkWindows(Dataset):
    """Every (chunk, start, rotation, flip) window of the chunks, fetched a batch at a time;
    with :class:`IntentChunks`, each window's intent index comes with it."""

    def __init__(
        self, chunks: Sequence[np.ndarray], length: int, stride: int, rotations: int, flip: bool
    ) -> None:
        self.length = length
        self.data = torch.from_numpy(np.concatenate(chunks).astype(np.int64))  # (S, 8)
        offsets = np.cumsum([0] + [len(c) for c in chunks[:-1]])
        kept = [i for i, c in enumerate(chunks) if len(c) >= length]
        starts = [offsets[i] + np.arange(0, len(chunks[i]) - length + 1, stride) for i in kept]
        self.starts = torch.from_numpy(np.concatenate(starts) if starts else np.zeros(0, int))
        self.intents = None  # each start's intent index, for IntentChunks
        if isinstance(chunks, IntentChunks):
            per_chunk = np.array([chunks.intents[i] for i in kept], dtype=np.int64)
            self.intents = torch.from_numpy(np.repeat(per_chunk, [len(s) for s in starts]))
        self.variants = rotations * (2 if flip else 1)
        self.rotations = rotations
        # orders[v] lists the source channel of each output channel for variant v
        self.orders = rotation_orders(N_CHANNELS, rotations, flip)

    def __len__(self) -> int:
        return int(self.starts.numel()) * self.variants

    def __getitems__(self, indices: list[int]) -> tuple[torch.Tensor, ...]:
        """``(x, y)``: inputs (B, L - 1, 8) and channel-0 targets (B, L - 1); then the
        windows' intent indices (B,) when the chunks are :class:`IntentChunks`."""
        index = torch.as_tensor(indices)
        starts, variants = self.starts[index // self.variants], index % self.variants
        steps = starts[:, None] + torch.arange(self.length)  # (B, L)
        windows = self.data[steps]  # (B, L, 8)
        order = self.orders[variants][:, None, :].expand(-1, self.length, -1)
        windows = torch.gather(windows, 2, order)
        if self.intents is None:
            return windows[:, :-1], windows[:, 1:, 0]
        return windows[:, :-1], windows[:, 1:, 0], self.intents[index // self.variants]

    def __getitem__(self, index: int) -> tuple[torch.Tensor, ...]:
        return tuple(part[0] for part in self.__getitems__([index]))


def _identity_collate(batch: Any) -> Any:
    return batch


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


class ChunkDataModule(L.LightningDataModule):
    """Training and validation windows from chunks split by chunk (see module doc)."""

    def __init__(
        self, chunks: Sequence[np.ndarray], block_size: int, config: TrainConfig, seed: int
    ) -> None:
        super().__init__()
        split = split_by_intent if isinstance(chunks, IntentChunks) else split_by_chunk
        train, val = split(chunks, config.val_fraction, seed)
        self.train_chunks, self.val_chunks = train, val
        length = block_size + 1
        self.config, self.seed = config, seed
        self.train_set = ChunkWindows(
            train, length, config.train_stride, config.rotations, config.flip
        )
        self.val_set = ChunkWindows(val, length, config.val_stride, config.rotations, config.flip)
        if not len(self.train_set):
            raise ValueError(f"no training chunk holds {length} samples")

    def train_dataloader(self) -> DataLoader:
        return DataLoader(
            self.train_set,
            batch_size=self.config.batch_size,
            shuffle=True,
            collate_fn=_identity_collate,
            generator=torch.Generator().manual_seed(self.seed),
        )

    def val_dataloader(self) -> DataLoader:
        # a fixed random subset, so every evaluation scores the same windows
        n = min(len(self.val_set), self.config.val_batches * self.config.batch_size)
        subset = torch.randperm(len(self.val_set), generator=torch.Generator().manual_seed(0))
        return DataLoader(
            self.val_set,
            batch_size=self.config.batch_size,
            sampler=subset[:n].tolist(),
            collate_fn=_identity_collate,
        )

    @property
    def has_validation(self) -> bool:
        return len(self.val_set) > 0


class StepSnapshots(L.Callback):
    """The network's weights (CPU copies) at each of ``steps``: 0 before the first optimiser
    step, ``s`` once ``s`` steps are done."""

    def __init__(self, steps: Sequence[int]) -> None:
        self.steps = set(steps)
        self.states: dict[int, dict[str, torch.Tensor]] = {}

    def _keep(self, step: int, module: L.LightningModule) -> None:
        if step in self.steps and step not in self.states:
            self.states[step] = {
                k: v.detach().cpu().clone() for k, v in module.model.state_dict().items()
            }

    def on_train_start(self, trainer: L.Trainer, module: L.LightningModule) -> None:
        self._keep(trainer.global_step, module)

    def on_train_batch_end(self, trainer: L.Trainer, module: L.LightningModule, *_: Any) -> None:
        self._keep(trainer.global_step, module)


class GeneratorModule(L.LightningModule):
    """Any generator network ``model(x, targets) -> (output, loss)`` with ``param_groups``;
    a batch with a third tensor (the windows' intents) goes in as ``intent=``."""

    def __init__(self, model: nn.Module, config: TrainConfig) -> None:
        super().__init__()
        self.model, self.config = model, config

    def _loss(self, batch: tuple[torch.Tensor, ...]) -> torch.Tensor:
        x, targets, *intent = batch
        if intent:
            return self.model(x, targets, intent=intent[0])[1]
        return self.model(x, targets)[1]

    def training_step(self, batch: tuple[torch.Tensor, ...], _: int) -> torch.Tensor:
        loss = self._loss(batch)
        self.log("train_loss", loss, prog_bar=True)
        return loss

    def validation_step(self, batch: tuple[torch.Tensor, ...], _: int) -> None:
        self.log("val_loss", self._loss(batch), prog_bar=True)

    def configure_optimizers(self) -> dict[str, Any]:
        c = self.config
        optimizer = torch.optim.AdamW(
            self.model.param_groups(c.weight_decay), lr=c.lr, betas=c.betas
        )
        schedule = torch.optim.lr_scheduler.LambdaLR(optimizer, lambda step: lr_factor(step, c))
        return {"optimizer": optimizer, "lr_scheduler": {"scheduler": schedule, "interval": "step"}}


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


def train_generator(
    model: nn.Module,
    chunks: Sequence[np.ndarray],
    config: TrainConfig,
    seed: int,
    *,
    logger: Any = False,
    work_dir: Path | None = None,
    checkpoint_dir: Path | None = None,
    snapshots: dict[int, dict[str, torch.Tensor]] | None = None,
) -> TrainResult:
    """Train ``model`` in place on ``chunks``; it ends holding the best validation weights.

    ``chunks`` are one intent's, or :class:`IntentChunks` for an intent-conditioned model.
    ``snapshots`` receives the raw weights at each of ``config.snapshot_steps`` the run
    reached (an early stop leaves the later ones out).

    With a ``checkpoint_dir``, the best and the last checkpoint of every validation are kept
    there, and a run that finds a ``last.ckpt`` left by an interrupted one resumes from it
    (weights, optimiser, schedule and step; the data order restarts, so a resumed run is not
    bit-identical to an uninterrupted one). An unreadable ``last.ckpt`` (killed mid-write) is
    reported and training starts over.
    """
    labelled = isinstance(chunks, IntentChunks)
    if labelled != bool(getattr(model.config, "n_intents", 0)):
        raise ValueError(
            "IntentChunks train an intent-conditioned model (n_intents > 0), and such a model"
            " trains on nothing else"
        )
    L.seed_everything(seed, workers=True, verbose=False)
    data = ChunkDataModule(chunks, model.config.block_size, config, seed)
    with tempfile.TemporaryDirectory(dir=work_dir) as tmp, quiet_lightning():
        root = Path(checkpoint_dir) if checkpoint_dir is not None else Path(tmp)
        kept = StepSnapshots(config.snapshot_steps)
        training = early_stopping_trainer(
            root=root,
            validating=data.has_validation,
            patience=config.patience,
            stage="generator training",
            progress_bar=config.progress_bar,
            extra_callbacks=(kept,) if config.snapshot_steps else (),
            checkpoint_args={"save_last": checkpoint_dir is not None},
            max_steps=config.max_steps,
            val_check_interval=config.val_every_steps if data.has_validation else None,
            check_val_every_n_epoch=None,
            gradient_clip_val=config.grad_clip,
            accelerator=config.accelerator,
            devices=config.devices,
            strategy=config.strategy,
            precision=config.precision,
            logger=logger,
            deterministic=True,
            default_root_dir=tmp,
            **config.extra_trainer_args,
        )
        trainer, checkpoint = training.trainer, training.checkpoint
        module = GeneratorModule(model, config)
        resume, resumed_from = _resumable(root / "last.ckpt") if checkpoint_dir else (None, None)
        trainer.fit(module, datamodule=data, ckpt_path=resume)
        best, losses, steps = None, list(training.history.losses), int(trainer.global_step)
        if snapshots is not None:
            snapshots.update(kept.states)
        if checkpoint is not None and checkpoint.best_model_path:
            state = torch.load(checkpoint.best_model_path, map_location="cpu", weights_only=False)
            module.load_state_dict(state["state_dict"])
            best, spawned = _best_score(checkpoint, state), _history(state)
            if not losses and spawned:  # a spawned (DDP) run: its callbacks lived in workers
                losses, steps = spawned, max(steps, int(state["global_step"]))
    model.eval()
    floor = (
        step_change_floor(data.train_chunks).nll(data.val_chunks) if data.has_validation else None
    )
    return TrainResult(best, tuple(losses), steps, resumed_from, floor, config.val_every_steps)


def _best_score(checkpoint: ModelCheckpoint, state: dict[str, Any]) -> float:
    """The best ``val_loss``: the callback's own, or, after a spawned run, the checkpoint's."""
    if checkpoint.best_model_score is not None:
        return float(checkpoint.best_model_score)
    saved = next(v for k, v in state["callbacks"].items() if k.startswith("ModelCheckpoint"))
    return float(saved["best_model_score"])


def _history(state: dict[str, Any]) -> list[float]:
    return next(
        (v["losses"] for k, v in state.get("callbacks", {}).items() if k == "ValLossHistory"), []
    )


def _resumable(last: Path) -> tuple[str | None, int | None]:
    """``(path, step)`` of a readable checkpoint left by an interrupted run, else Nones."""
    if not last.is_file():
        return None, None
    try:
        state = torch.load(last, map_location="cpu", weights_only=False)
        return str(last), int(state["global_step"])
    except Exception as exc:  # a checkpoint cut short by the kill: start over
        warnings.warn(
            f"{last}: unreadable checkpoint ({type(exc).__name__}); training starts over",
            RuntimeWarning,
            stacklevel=3,
        )
        last.unlink(missing_ok=True)
        return None, None
