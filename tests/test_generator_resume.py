"""A generator training killed mid-way resumes from its last checkpoint when run again.

The first training runs in a child process that is SIGKILLed (no clean-up of any kind) once
its last checkpoint is past the first validation; the same fit_or_load call is then made here,
and must pick that checkpoint up, finish, store the model and drop the checkpoints.
"""

import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from chatemg.generators.chatemg import ChatEMGGenerator
from chatemg.generators.networks.model import preset
from chatemg.generators.networks.recipe import TrainConfig
from chatemg.intents import Intent
from chatemg.zoo.reuse import fit_or_load, reuse_key
from chatemg.zoo.store import TRAINING, GeneratorStore

from builders import wait_for

TRAIN = dict(
    max_steps=400, batch_size=8, warmup_steps=5, val_every_steps=5, val_batches=1, patience=1000,
    progress_bar=False,
)  # fmt: skip

CHILD = """
import sys
import numpy as np
from chatemg.generators.chatemg import ChatEMGGenerator
from chatemg.generators.networks.model import preset
from chatemg.zoo.reuse import fit_or_load
from chatemg.zoo.store import GeneratorStore
from chatemg.generators.networks.recipe import TrainConfig
from chatemg.intents import Intent
rngs = [np.random.default_rng(i) for i in range(4)]
chunks = [rng.integers(10, 60, size=(300, 8)).astype(np.int16) for rng in rngs]
generator = ChatEMGGenerator(model=preset("chatemg_tiny"), train=TrainConfig(**{train!r}))
fit_or_load(generator, chunks, Intent.OPEN, 0, GeneratorStore(sys.argv[1]))
"""


def chunks() -> list[np.ndarray]:
    return [
        np.random.default_rng(i).integers(10, 60, size=(300, 8)).astype(np.int16) for i in range(4)
    ]


def make_generator() -> ChatEMGGenerator:
    return ChatEMGGenerator(model=preset("chatemg_tiny"), train=TrainConfig(**TRAIN))


def checkpoint_step(path: Path) -> int:
    """The step a checkpoint holds; -1 while it is missing or still being written."""
    try:
        return int(torch.load(path, map_location="cpu", weights_only=False)["global_step"])
    except (OSError, RuntimeError, EOFError, KeyError):
        return -1


@pytest.mark.slow
def test_a_killed_training_resumes_from_its_checkpoint(tmp_path):
    store = GeneratorStore(tmp_path / "store")
    key = reuse_key(make_generator(), chunks(), Intent.OPEN, 0)
    last = tmp_path / "store" / TRAINING / key / "last.ckpt"
    log = tmp_path / "child.log"
    with log.open("w") as out:
        child = subprocess.Popen(
            [sys.executable, "-c", CHILD.format(train=TRAIN), str(tmp_path / "store")],
            stdout=subprocess.DEVNULL, stderr=out,
        )  # fmt: skip
    past_first = 2 * TRAIN["val_every_steps"]  # resuming must take the latest, not the first
    wait_for(
        lambda: checkpoint_step(last) >= past_first, f"a step-{past_first} checkpoint", child, log
    )
    os.kill(child.pid, signal.SIGKILL)
    child.wait()
    assert store.get(key) is None  # the killed run stored no model

    generator = make_generator()
    reused = fit_or_load(generator, chunks(), Intent.OPEN, 0, store)
    assert not reused
    resumed = generator.result.resumed_from_step
    assert resumed is not None and resumed >= past_first
    assert generator.result.steps == TRAIN["max_steps"]
    assert store.get(key) is not None and not (tmp_path / "store" / TRAINING / key).exists()


def test_an_unreadable_last_checkpoint_restarts_the_training(tmp_path):
    store = GeneratorStore(tmp_path / "store")
    short = {**TRAIN, "max_steps": 10}
    generator = ChatEMGGenerator(model=preset("chatemg_tiny"), train=TrainConfig(**short))
    key = reuse_key(generator, chunks(), Intent.OPEN, 0)
    (store.checkpoints(key) / "last.ckpt").write_bytes(b"cut short by a kill")
    with pytest.warns(RuntimeWarning, match="unreadable checkpoint"):
        fit_or_load(generator, chunks(), Intent.OPEN, 0, store)
    assert generator.result.resumed_from_step is None and generator.result.steps == 10
    assert store.get(key) is not None
