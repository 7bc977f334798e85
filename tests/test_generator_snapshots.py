"""Snapshots: one training run's raw weights at chosen steps, each a model of its own (the
points of a dose-response), all from one training."""

from dataclasses import replace

import numpy as np
import pytest
import torch

from chatemg.generators.chatemg import ChatEMGGenerator
from chatemg.generators.networks.model import preset
from chatemg.generators.networks.recipe import TrainConfig
from chatemg.intents import Intent
from chatemg.zoo.reuse import fit_or_load, reuse_key
from chatemg.zoo.store import GeneratorStore

TRAIN = TrainConfig(
    max_steps=6, batch_size=4, warmup_steps=1, val_every_steps=3, val_batches=1, patience=1000,
    progress_bar=False, snapshot_steps=(0, 3, 6),
)  # fmt: skip


@pytest.fixture(scope="module")
def chunks():
    rngs = [np.random.default_rng(i) for i in range(4)]
    return [rng.integers(10, 60, size=(120, 8)).astype(np.int16) for rng in rngs]


def generator(snapshot=None, train=TRAIN):
    return ChatEMGGenerator(
        model=preset("chatemg_tiny", block_size=32), train=train, snapshot=snapshot
    )


def weights(g: ChatEMGGenerator) -> dict[str, torch.Tensor]:
    return {k: v.clone() for k, v in g.network.state_dict().items()}


def same(a: dict, b: dict) -> bool:
    return all(torch.equal(a[k], b[k]) for k in a)


def test_a_run_keeps_its_weights_at_each_snapshot_step(chunks):
    run = generator()
    run.fit(chunks, seed=0)
    assert set(run.snapshots) == {0, 3, 6}
    untrained = generator(train=replace(TRAIN, max_steps=0, snapshot_steps=()))
    untrained.fit(chunks, seed=0)
    assert same(run.snapshots[0], weights(untrained))  # step 0: the initialised network
    assert not same(run.snapshots[0], run.snapshots[6])
    at_three = generator(snapshot=3)
    at_three.fit(chunks, seed=0)
    assert same(weights(at_three), run.snapshots[3])


def test_every_snapshot_of_a_run_is_a_model_of_its_own_from_one_training(tmp_path, chunks):
    store = GeneratorStore(tmp_path)
    early, late = generator(snapshot=0), generator(snapshot=6)
    assert fit_or_load(early, chunks, Intent.OPEN, 0, store) is False  # the run is trained
    assert fit_or_load(late, chunks, Intent.OPEN, 0, store) is True  # and read back
    keys = {reuse_key(g, chunks, Intent.OPEN, 0) for g in (early, late, generator())}
    assert len(keys) == 3 and all(store.get(k) is not None for k in keys)
    assert not same(weights(early), weights(late))
    again = generator(snapshot=6)
    assert fit_or_load(again, chunks, Intent.OPEN, 0, store) is True  # its own entry now
    assert same(weights(again), weights(late))
    prompts = np.random.default_rng(0).integers(10, 60, size=(2, 32, 8)).astype(np.int16)
    assert not np.array_equal(early.complete(prompts, 16, 0), late.complete(prompts, 16, 0))


def test_a_snapshot_must_be_a_step_the_run_keeps():
    with pytest.raises(ValueError, match=r"not among train\.snapshot_steps"):
        generator(snapshot=4)
    with pytest.raises(ValueError, match=r"outside 0\.\.max_steps"):
        replace(TRAIN, snapshot_steps=(0, 7))
