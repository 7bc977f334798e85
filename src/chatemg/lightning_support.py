"""What every Lightning training in chatemg shares: quiet start-up, progress, validation curve.

Generators and the transformer classifier are trained many times per sweep; Lightning's
per-run device lines, tips and data-loader hints would bury the one line per job a person
follows, and each training reports its validation-loss curve the same way. A progress bar
draws only on a terminal (:func:`progress`).
"""

from __future__ import annotations

import logging
import sys
import time
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import lightning as L
from lightning.pytorch.callbacks import EarlyStopping, ModelCheckpoint

log = logging.getLogger(__name__)


class ValLossHistory(L.Callback):
    """The ``val_loss`` of every validation run (sanity checks excluded).

    The history travels in checkpoints (``state_dict``), so a resumed run keeps its earlier
    losses and a spawned DDP run, whose callbacks live in worker processes, can be read back.
    """

    def __init__(self) -> None:
        self.losses: list[float] = []

    def on_validation_epoch_end(self, trainer: L.Trainer, module: L.LightningModule) -> None:
        if not trainer.sanity_checking and "val_loss" in trainer.callback_metrics:
            self.losses.append(float(trainer.callback_metrics["val_loss"]))

    def state_dict(self) -> dict[str, list[float]]:
        return {"losses": list(self.losses)}

    def load_state_dict(self, state_dict: dict[str, list[float]]) -> None:
        self.losses = list(state_dict["losses"])


@contextmanager
def quiet_lightning() -> Iterator[None]:
    """Silence Lightning's per-run info lines and data-loader hints; progress bars stay."""
    loggers = [logging.getLogger(name) for name in ("lightning.pytorch", "lightning.fabric")]
    levels = [logger.level for logger in loggers]
    for logger in loggers:
        logger.setLevel(logging.WARNING)
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=".*does not have many workers.*")
            warnings.filterwarnings("ignore", message=".*no `val_dataloader`.*")
            # torch 2.13 deprecates a pytree class Lightning 2.6 still checks on every fit
            warnings.filterwarnings("ignore", message=r".*isinstance\(treespec, LeafSpec\).*")
            # resuming an interrupted generator training: its own folder, mid-epoch on purpose
            warnings.filterwarnings("ignore", message=".*exists and is not empty.*")
            warnings.filterwarnings("ignore", message=".*dataloader is not resumable.*")
            yield
    finally:
        for logger, level in zip(loggers, levels, strict=True):
            logger.setLevel(level)


def progress(wanted: bool, stage: str) -> tuple[bool, list[L.Callback]]:
    """``enable_progress_bar`` and the callbacks that show a training's progress, if ``wanted``.

    Lightning's bar redraws itself with carriage returns on stdout: a bar on a terminal, but in
    a file or a SLURM log every frame stays (hundreds of KB per training). Off a terminal the
    progress is one log line per finished training (:class:`FinishedLine`).
    """
    if not wanted:
        return False, []
    if sys.stdout.isatty():
        return True, []
    return False, [FinishedLine(stage)]


class FinishedLine(L.Callback):
    """One ``logging`` line when a training ends: ``stage``, its steps, epochs, last
    ``val_loss`` and seconds (from the first process only, under DDP)."""

    def __init__(self, stage: str) -> None:
        self.stage = stage
        self.started = time.perf_counter()

    def on_fit_start(self, trainer: L.Trainer, module: L.LightningModule) -> None:
        self.started = time.perf_counter()

    def on_fit_end(self, trainer: L.Trainer, module: L.LightningModule) -> None:
        if not trainer.is_global_zero:
            return
        loss = trainer.callback_metrics.get("val_loss")
        shown = f", val_loss {float(loss):.4f}" if loss is not None else ""
        seconds = time.perf_counter() - self.started
        log.info(
            "%s finished: %d steps, %d epochs%s (%.0f s)",
            self.stage, trainer.global_step, trainer.current_epoch, shown, seconds,
        )  # fmt: skip


@dataclass(frozen=True)
class Training:
    """A trainer built by :func:`early_stopping_trainer` and the callbacks read after its fit."""

    trainer: L.Trainer
    history: ValLossHistory
    checkpoint: ModelCheckpoint | None  # None: nothing to validate on, so nothing kept


def early_stopping_trainer(
    *,
    root: Path | str,
    validating: bool,
    patience: int,
    stage: str,
    progress_bar: bool,
    extra_callbacks: tuple[L.Callback, ...] = (),
    checkpoint_args: dict[str, Any] | None = None,
    **trainer_args: Any,
) -> Training:
    """A quiet Lightning trainer that keeps the best ``val_loss`` weights and stops after
    ``patience`` validations without a better one, as every training here does.

    Without validation data (``validating`` false) it neither validates, checkpoints nor
    stops early. ``checkpoint_args`` reach :class:`ModelCheckpoint` (what else to save),
    ``trainer_args`` the trainer (its length, devices, precision, logger...): what differs
    between a classifier and a generator is said there, and nothing else is written twice.
    """
    history = ValLossHistory()
    bar, progress_lines = progress(progress_bar, stage)
    callbacks: list[L.Callback] = [history, *progress_lines, *extra_callbacks]
    checkpoint = None
    if validating:
        checkpoint = ModelCheckpoint(
            dirpath=root, monitor="val_loss", save_top_k=1, **(checkpoint_args or {})
        )
        callbacks += [checkpoint, EarlyStopping(monitor="val_loss", patience=patience)]
    trainer_args.setdefault("logger", False)
    trainer_args.setdefault("default_root_dir", root)
    trainer = L.Trainer(
        limit_val_batches=1.0 if validating else 0,
        num_sanity_val_steps=0,
        callbacks=callbacks,
        enable_checkpointing=validating,
        enable_progress_bar=bar,
        enable_model_summary=False,
        **trainer_args,
    )
    return Training(trainer, history, checkpoint)
