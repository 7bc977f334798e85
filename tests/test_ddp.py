"""Generator training on Lightning's DDP: 2 CPU processes with the gloo backend (slow).

ddp_spawn runs the training in worker processes; the main process must end holding the best
weights, the best validation loss and the loss history, exactly as a single-process run does.
"""

import numpy as np
import pytest
import torch

from chatemg.generators.model import ChatEMG, preset
from chatemg.generators.training import TrainConfig, train_generator

from builders import run_bench


def chunks(seed: int = 0) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    return [rng.integers(100, 300, size=(400, 8)) for _ in range(5)]


@pytest.mark.slow
def test_generator_trains_on_two_ddp_processes():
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


@pytest.mark.slow
def test_a_synthetic_job_trains_its_generators_with_trainer_ddp(tmp_path):
    result = run_bench(
        tmp_path, "experiment=single", "trainer=ddp", "generator=chatemg_tiny", "n_synthetic=10",
        "data.options.n_subjects=2", "data.options.recordings_per_condition=1", timeout=1200,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr[-3000:]
