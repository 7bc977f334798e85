"""Generator training on Lightning's DDP: 2 CPU processes with the gloo backend (slow).

ddp_spawn runs the training in worker processes; the main process must end holding the best
weights, the best validation loss and the loss history, exactly as a single-process run does.
The two ranks must have trained one model on two shards of the data: each writes what it
computed, and their gradients and weights agree although their batches differ. A benchmark
job with ``trainer=ddp`` must train every generator that way, not merely exit 0.
"""

import hashlib
import itertools
import json
from collections.abc import Iterable
from pathlib import Path

import numpy as np
import pytest
import torch

from chatemg import lightning_support
from chatemg.generators.networks.model import ChatEMG, preset
from chatemg.generators.networks.recipe import TrainConfig
from chatemg.generators.networks.training import train_generator
from chatemg.lightning_support import ValLossHistory

from builders import bench


def chunks(seed: int = 0) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    return [rng.integers(100, 300, size=(400, 8)) for _ in range(5)]


def digest(tensors: Iterable[torch.Tensor]) -> str:
    return hashlib.sha256(b"".join(t.detach().cpu().numpy().tobytes() for t in tensors)).hexdigest()


class RankRecord(ValLossHistory):
    """The training's loss history, which also writes what its rank computed to
    ``fit<n>-rank<r>.json`` in ``folder`` (``n``: which training of the process this is):
    world size, first batch's loss, first step's gradients (after DDP's all-reduce) and final
    weights. It keeps its parent's state key, so the main process still reads the spawned
    run's history from the checkpoint."""

    def __init__(self, folder: Path, fit: int = 0) -> None:
        super().__init__()
        self.folder, self.fit, self.record = folder, fit, {}

    @property
    def state_key(self) -> str:
        return ValLossHistory.__qualname__

    def on_train_batch_end(self, trainer, module, outputs, batch, batch_idx) -> None:
        self.record.setdefault("first_loss", float(outputs["loss"]))

    def on_before_optimizer_step(self, trainer, module, optimizer) -> None:
        if "first_gradients" not in self.record:
            self.record["first_gradients"] = digest(p.grad for p in module.parameters())

    def on_fit_end(self, trainer, module) -> None:
        self.record |= {"rank": trainer.global_rank, "world_size": trainer.world_size}
        self.record["weights"] = digest(module.parameters())
        name = f"fit{self.fit}-rank{trainer.global_rank}.json"
        (self.folder / name).write_text(json.dumps(self.record))


def records_by_fit(folder: Path) -> dict[str, list[dict]]:
    """Each training's rank records (:class:`RankRecord`), rank 0 first."""
    fits: dict[str, list[dict]] = {}
    for path in sorted(folder.glob("fit*-rank*.json")):
        fits.setdefault(path.name.split("-")[0], []).append(json.loads(path.read_text()))
    return fits


@pytest.mark.slow
def test_generator_trains_on_two_ddp_processes(tmp_path, monkeypatch):
    # the trainer factory every training shares builds the history (early_stopping_trainer)
    monkeypatch.setattr(lightning_support, "ValLossHistory", lambda: RankRecord(tmp_path))
    model = ChatEMG(preset("chatemg_tiny", block_size=64))
    before = {k: v.clone() for k, v in model.state_dict().items()}
    config = TrainConfig(
        max_steps=20, batch_size=8, warmup_steps=2, val_every_steps=10, val_batches=2,
        accelerator="cpu", devices=2, strategy="ddp_spawn", progress_bar=False,
    )  # fmt: skip
    result = train_generator(model, chunks(), config, seed=0)
    assert result.steps == 20
    assert len(result.val_losses) == 2 and all(np.isfinite(result.val_losses))
    assert result.best_val_loss == min(result.val_losses)
    after = model.state_dict()
    assert any(not torch.equal(before[k], after[k]) for k in before)

    (ranks,) = records_by_fit(tmp_path).values()
    assert [(r["rank"], r["world_size"]) for r in ranks] == [(0, 2), (1, 2)]
    assert ranks[0]["first_loss"] != ranks[1]["first_loss"]  # each rank its own shard
    assert ranks[0]["first_gradients"] == ranks[1]["first_gradients"]  # all-reduced
    assert ranks[0]["weights"] == ranks[1]["weights"]  # one model


@pytest.mark.slow
def test_a_synthetic_job_trains_its_generators_with_trainer_ddp(tmp_path, monkeypatch):
    """In process, through Hydra's entry point as the command runs it, with the rank-recording
    history patched in as above: every generator training of the job ran on two processes
    that ended holding one model."""
    records = tmp_path / "ranks"
    records.mkdir()
    fits = itertools.count()
    monkeypatch.setattr(
        lightning_support, "ValLossHistory", lambda: RankRecord(records, next(fits))
    )
    result = bench(
        tmp_path, "experiment=single", "trainer=ddp", "generator=chatemg_tiny", "n_synthetic=10",
        "data.options.n_subjects=2", "data.options.recordings_per_condition=1",
    )  # fmt: skip
    assert result.returncode == 0, result.stderr[-3000:]
    trainings = records_by_fit(records)
    assert trainings, "no generator training recorded its ranks"
    for fit, ranks in trainings.items():
        assert [(r["rank"], r["world_size"]) for r in ranks] == [(0, 2), (1, 2)], fit
        assert ranks[0]["weights"] == ranks[1]["weights"], fit  # one model
