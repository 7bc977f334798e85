"""Generator training: windows and rotations, the split by chunk, schedule, and learning."""

import dataclasses

import numpy as np
import pytest
import torch

from chatemg.bench.figures import learning_curves_figure
from chatemg.generators.chatemg import ChatEMGGenerator
from chatemg.generators.networks.model import preset
from chatemg.generators.networks.recipe import TrainConfig, lr_factor, split_by_chunk
from chatemg.generators.networks.training import ChunkWindows


def sawtooth_chunks(n: int, length: int = 120, seed: int = 0) -> list[np.ndarray]:
    """Predictable chunks: each channel counts up from its own offset."""
    rng = np.random.default_rng(seed)
    t = np.arange(length)[:, None]
    return [((t * 7 + rng.integers(0, 999, size=8)) % 1000).astype(np.int16) for _ in range(n)]


def test_windows_targets_and_rotations():
    chunk = np.tile(np.arange(8, dtype=np.int16), (10, 1)) + 10 * np.arange(10)[:, None]
    ds = ChunkWindows([chunk], length=4, stride=3, rotations=8, flip=True)
    assert len(ds) == 3 * 16  # starts 0, 3, 6 x 8 rotations x 2 orders
    x, y = ds.__getitems__([0, 1, 8])
    assert x.shape == (3, 3, 8) and y.shape == (3, 3)
    assert x[0, 0].tolist() == list(range(8))
    assert x[1, 0].tolist() == [1, 2, 3, 4, 5, 6, 7, 0]  # rotation 1 puts channel 1 first
    assert x[2, 0].tolist() == [7, 6, 5, 4, 3, 2, 1, 0]  # flipped
    assert y[0].tolist() == [10, 20, 30]  # channel 0, one step ahead


def test_split_is_by_whole_chunk_and_seeded():
    chunks = sawtooth_chunks(10)
    train, val = split_by_chunk(chunks, 0.2, seed=0)
    assert (len(train), len(val)) == (8, 2)
    ids = lambda part: {id(c) for c in part}  # noqa: E731
    assert not ids(train) & ids(val) and ids(train) | ids(val) == ids(chunks)
    assert ids(split_by_chunk(chunks, 0.2, seed=0)[1]) == ids(val)
    assert len(split_by_chunk(chunks[:1], 0.2, seed=0)[1]) == 0
    with pytest.raises(ValueError, match="no training chunks"):
        split_by_chunk([], 0.2, seed=0)


def test_warmup_then_cosine_to_min_lr():
    c = TrainConfig(max_steps=100, warmup_steps=10, lr=1e-3, min_lr=1e-4)
    assert lr_factor(0, c) == pytest.approx(0.1) and lr_factor(9, c) == pytest.approx(1.0)
    assert lr_factor(100, c) == pytest.approx(0.1)
    assert lr_factor(30, c) > lr_factor(60, c) > lr_factor(90, c)


def test_a_warmup_fraction_scales_with_the_step_budget():
    short = TrainConfig(max_steps=100, warmup_steps=50, warmup_fraction=0.05)
    assert short.warmup == 5 and lr_factor(4, short) == pytest.approx(1.0)
    assert TrainConfig(max_steps=1000, warmup_fraction=0.05).warmup == 50
    with pytest.raises(ValueError, match="warmup_fraction must lie in"):
        TrainConfig(warmup_fraction=1.0)


def tiny_generator(**train) -> ChatEMGGenerator:
    recipe = dict(
        max_steps=60, batch_size=16, warmup_steps=5, val_every_steps=20, val_batches=4,
        rotations=2, progress_bar=False, lr=3e-3,
    )  # fmt: skip
    return ChatEMGGenerator(model=preset("chatemg_tiny"), train=TrainConfig(**recipe | train))


def test_training_lowers_validation_loss_and_round_trips(tmp_path):
    generator = tiny_generator()
    generator.fit(sawtooth_chunks(6), seed=0)
    losses = generator.result.val_losses
    assert len(losses) == 3 and losses[-1] < losses[0]
    assert generator.result.best_val_loss == pytest.approx(min(losses), rel=1e-5)
    assert 0 < generator.result.val_floor < losses[0] and generator.result.val_every_steps == 20
    figure = learning_curves_figure({"relax": generator.result}, "tiny")
    (line, floor) = figure.axes[0].get_lines()
    np.testing.assert_array_equal(line.get_xdata(), [20, 40, 60])
    assert floor.get_ydata()[0] == pytest.approx(generator.result.val_floor)
    prompts = np.stack([c[:64] for c in sawtooth_chunks(2, seed=5)])
    out = generator.complete(prompts, prompt_length=40, seed=0)
    np.testing.assert_array_equal(out[:, :40], prompts[:, :40])
    generator.save(tmp_path)
    reloaded = tiny_generator()
    reloaded.load(tmp_path)
    np.testing.assert_array_equal(reloaded.complete(prompts, 40, seed=0), out)


def test_same_seed_same_weights():
    # 12 steps, two validations: each step draws its batch and rotations from the seed as a
    # 60th would
    a, b = (
        tiny_generator(max_steps=12, val_every_steps=6),
        tiny_generator(max_steps=12, val_every_steps=6),
    )
    a.fit(sawtooth_chunks(4), seed=3)
    b.fit(sawtooth_chunks(4), seed=3)
    for pa, pb in zip(a.network.parameters(), b.network.parameters(), strict=True):
        assert torch.equal(pa, pb)


def test_early_stopping_ends_training_when_validation_stops_improving():
    """Steps far below a float32 weight's resolution change nothing, so validation never
    improves: training stops after ``patience`` checks instead of running to ``max_steps``."""
    generator = tiny_generator(patience=2, min_lr=1e-12, val_every_steps=5)
    generator.train = dataclasses.replace(generator.train, lr=1e-12, max_steps=400)
    generator.fit(sawtooth_chunks(6), seed=0)
    result = generator.result
    assert len(result.val_losses) == 3  # the first check, then `patience` without improvement
    assert result.steps == 3 * generator.train.val_every_steps < generator.train.max_steps
