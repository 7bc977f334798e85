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

A model whose channels are drawn jointly (``ChatEMGConfig.joint_channels``) is teacher-forced on
the true changes of the channels drawn before channel 0 at the step it predicts: its targets are
the whole next step (all channels, rotated as the input), of which the loss scores channel 0
(:meth:`~chatemg.generators.networks.model.ChatEMG.forward`).
"""

from __future__ import annotations

import tempfile
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import lightning as L
import numpy as np
import torch
from lightning.pytorch.callbacks import ModelCheckpoint
from torch import nn
from torch.utils.data import DataLoader, Dataset

from chatemg.generators.networks.channels import rotation_orders
from chatemg.generators.networks.recipe import (
    IntentChunks,
    TrainConfig,
    TrainResult,
    lr_factor,
    split_by_chunk,
    split_by_intent,
)
from chatemg.generators.scoring.scores import step_change_floor
from chatemg.lightning_support import early_stopping_trainer, quiet_lightning
from chatemg.recording import N_CHANNELS


class ChunkWindows(Dataset):
    """Every (chunk, start, rotation, flip) window of the chunks, fetched a batch at a time;
    with :class:`IntentChunks`, each window's intent index comes with it. ``whole_step``: the
    targets are every channel of the next step (a joint model's), not channel 0 alone."""

    def __init__(
        self,
        chunks: Sequence[np.ndarray],
        length: int,
        stride: int,
        rotations: int,
        flip: bool,
        whole_step: bool = False,
    ) -> None:
        self.length, self.whole_step = length, whole_step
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
        """``(x, y)``: inputs (B, L - 1, 8) and channel-0 targets (B, L - 1) (with
        ``whole_step``, the next steps (B, L - 1, 8)); then the windows' intent indices (B,)
        when the chunks are :class:`IntentChunks`."""
        index = torch.as_tensor(indices)
        starts, variants = self.starts[index // self.variants], index % self.variants
        steps = starts[:, None] + torch.arange(self.length)  # (B, L)
        windows = self.data[steps]  # (B, L, 8)
        order = self.orders[variants][:, None, :].expand(-1, self.length, -1)
        windows = torch.gather(windows, 2, order)
        targets = windows[:, 1:] if self.whole_step else windows[:, 1:, 0]
        if self.intents is None:
            return windows[:, :-1], targets
        return windows[:, :-1], targets, self.intents[index // self.variants]

    def __getitem__(self, index: int) -> tuple[torch.Tensor, ...]:
        return tuple(part[0] for part in self.__getitems__([index]))


def _identity_collate(batch: Any) -> Any:
    return batch


class ChunkDataModule(L.LightningDataModule):
    """Training and validation windows from chunks split by chunk (see module doc);
    ``whole_step``: targets of every channel (:class:`ChunkWindows`)."""

    def __init__(
        self,
        chunks: Sequence[np.ndarray],
        block_size: int,
        config: TrainConfig,
        seed: int,
        whole_step: bool = False,
    ) -> None:
        super().__init__()
        split = split_by_intent if isinstance(chunks, IntentChunks) else split_by_chunk
        train, val = split(chunks, config.val_fraction, seed)
        self.train_chunks, self.val_chunks = train, val
        length = block_size + 1
        self.config, self.seed = config, seed
        rotations, flip = config.rotations, config.flip
        self.train_set = ChunkWindows(
            train, length, config.train_stride, rotations, flip, whole_step
        )
        self.val_set = ChunkWindows(val, length, config.val_stride, rotations, flip, whole_step)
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
    joint = bool(getattr(model.config, "joint_channels", False))  # taught the whole next step
    data = ChunkDataModule(chunks, model.config.block_size, config, seed, whole_step=joint)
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
