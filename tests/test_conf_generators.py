"""Every generator config instantiates to the interface; the tiny one runs end to end."""

import numpy as np
import pytest
from hydra.utils import instantiate

from chatemg.config import group_option, group_options
from chatemg.generators.interface import IntentGenerator
from chatemg.generators.networks.model import PRESETS, preset

NAMES = group_options("generator")


def test_the_expected_generators_exist():
    expected = {"chatemg", "chatemg_paper", "chatemg_tiny", "jitter", "magnitude_warp"}
    assert expected | {"time_warp", "variational", "flow"} <= set(NAMES)


@pytest.mark.parametrize("name", NAMES)
def test_config_instantiates(name):
    generator = instantiate(group_option("generator", name))
    assert isinstance(generator, IntentGenerator)


def test_model_configs_are_the_presets():
    paper = instantiate(group_option("generator", "chatemg_paper"))
    assert paper.model == PRESETS["chatemg_paper"]  # the reference recipe, untouched
    cpu = instantiate(group_option("generator", "chatemg"))
    assert cpu.model == preset(
        "chatemg", value_embedding="smooth", step_prior=True, momentum_reach=20, dropout=0.0
    )
    assert (cpu.train.lr, cpu.train.batch_size, cpu.train.warmup_fraction) == (3e-3, 8, 0.025)


def test_tiny_generator_fits_and_keeps_prompts():
    # 5 of the recipe's 30 steps (6 s of 256-step contexts on one thread): the same training
    # code runs, and what is checked is the decoding
    generator = instantiate(group_option("generator", "chatemg_tiny"), train={"max_steps": 5})
    assert generator.train.lr == 3e-3  # the rest of the recipe's training stays
    rng = np.random.default_rng(0)
    chunks = [rng.integers(10, 60, size=(400, 8)).astype(np.int16) for _ in range(4)]
    generator.fit(chunks, seed=0)
    assert generator.training_result().steps == 5
    windows = np.stack([chunks[0][:256], chunks[1][:256]])
    out = generator.complete(windows, 150, seed=0)
    assert out.shape == (2, 256, 8)
    np.testing.assert_array_equal(out[:, :150], windows[:, :150])
    tail_changed = windows.copy()
    tail_changed[:, 150:] = 999
    np.testing.assert_array_equal(generator.complete(tail_changed, 150, seed=0), out)
