"""Proper scores and their baselines on arrays whose answers are known by hand."""

import math

import numpy as np
import pytest
import torch

from chatemg.generators.chatemg import ChatEMGGenerator
from chatemg.generators.networks.model import ChatEMG, preset, smooth_value_features
from chatemg.generators.scoring.scores import (
    energy_score,
    energy_score_real,
    momentum_floor,
    nearest_continuations,
    random_walk,
    step_change_floor,
)


def test_energy_score_of_a_point_forecast_is_its_distance_over_the_generated_steps():
    real = np.zeros((1, 4, 2))
    forecast = real.copy()
    forecast[0, 2:] = 999.0  # 2 generated steps x 2 channels, each off by the whole range
    forecast[0, :2] = 500.0  # the prompt is not scored
    assert energy_score(real, forecast[:, None], prompt_length=2) == pytest.approx([2.0])


def test_two_identical_samples_score_as_one_point_forecast():
    rng = np.random.default_rng(0)
    real, guess = rng.integers(0, 1000, (2, 3, 10, 8))
    one = energy_score(real, guess[:, None], 4)
    two = energy_score(real, np.stack([guess, guess], axis=1), 4)
    np.testing.assert_allclose(two, one)


def test_spread_that_covers_the_truth_scores_better_than_a_wrong_point():
    real = np.full((1, 2, 1), 500.0)
    point = np.full((1, 1, 2, 1), 600.0)
    spread = np.stack([np.full((2, 1), 400.0), np.full((2, 1), 600.0)])[None]
    # point: |100|/999; spread: 100/999 - 0.5 * 200/999 = 0
    assert energy_score(real, point, 1)[0] == pytest.approx(100 / 999)
    assert energy_score(real, spread, 1)[0] == pytest.approx(0.0)


def test_energy_score_rejects_mismatched_shapes():
    with pytest.raises(ValueError, match="samples"):
        energy_score(np.zeros((2, 5, 8)), np.zeros((2, 3, 4, 8)), 2)


def test_real_reference_scores_other_windows_continuations_from_the_prompts_last_step():
    # three windows of three chunks; each continues flat from its own level, so re-based to
    # the scored prompt's last step every completion equals the truth: the reference is 0
    windows = np.stack([np.full((6, 2), level) for level in (100, 400, 700)])
    origins = np.array([[0, 0], [1, 0], [2, 0]])
    assert energy_score_real(windows, origins, np.arange(3), 3, m=2, seed=0) == 0.0


def test_real_reference_never_draws_a_window_that_shares_a_sample_with_the_scored_one():
    rng = np.random.default_rng(0)
    windows = rng.integers(0, 1000, (4, 6, 2))
    # windows 0-2 overlap in one chunk (starts 0, 2, 4; length 6), window 3 lies apart: window 0
    # has one window apart, too few for an ensemble; window 3 has all three
    origins = np.array([[0, 0], [0, 2], [0, 4], [1, 0]])
    assert energy_score_real(windows, origins, np.array([0]), 3, m=8, seed=0) is None
    drawn = energy_score_real(windows, origins, np.array([3]), 3, m=8, seed=0)
    shifted = windows[:3] + (windows[3, 2] - windows[:3, 2])[:, None]
    completions = np.repeat(windows[3][None], 3, axis=0)
    completions[:, 3:] = np.clip(shifted[:, 3:], 0, 999)
    assert drawn == pytest.approx(energy_score(windows[3:], completions[None], 3)[0])


def test_floor_learns_the_one_step_changes_and_keeps_unseen_ones_finite():
    ramp = np.repeat(np.arange(100, 400)[:, None], 8, axis=1)  # every change is +1
    floor = step_change_floor([ramp], alpha=1e-6)
    assert floor.nll([ramp]) == pytest.approx(0.0, abs=1e-3)
    backwards = ramp[::-1].copy()  # every change is -1: never seen, large but finite
    assert 10.0 < floor.nll([backwards]) < math.inf


def test_floor_of_a_coin_flip_walk_is_log_two():
    rng = np.random.default_rng(0)
    steps = rng.choice([-1, 1], size=(20000, 8))
    walk = 500 + np.cumsum(steps, axis=0)
    floor = step_change_floor([walk], alpha=1e-6)
    assert floor.nll([walk]) == pytest.approx(math.log(2), abs=0.01)


def test_random_walk_keeps_the_prompt_and_steps_by_real_changes():
    chunk = np.repeat((np.arange(50) * 3)[:, None], 8, axis=1)  # every change is +3
    windows = np.full((2, 10, 8), 200)
    walks = random_walk(windows, 4, [chunk], m=3, seed=0)
    assert walks.shape == (2, 3, 10, 8)
    np.testing.assert_array_equal(walks[:, :, :4], 200)
    np.testing.assert_array_equal(np.diff(walks[:, :, 3:], axis=2), 3)


def test_nearest_continuations_are_the_real_continuations_of_the_closest_prompts():
    rng = np.random.default_rng(0)
    chunk = rng.integers(0, 1000, (200, 8))
    query = chunk[40:60].copy()
    query[10:] = 0  # the continuation to be guessed
    out = nearest_continuations(query[None], 10, [chunk], m=1, stride=1)
    np.testing.assert_array_equal(out[0, 0, :10], query[:10])
    np.testing.assert_array_equal(out[0, 0, 10:], chunk[50:60])


def test_smooth_value_features_make_near_values_more_alike_than_far_ones():
    features = smooth_value_features(1000, 64)
    kernel = features @ features[500]
    assert kernel[500] > kernel[501] > kernel[510] > kernel[600]
    assert kernel.argmax() == 500


def test_smooth_values_start_a_model_near_the_floor_a_random_one_far_above_it():
    rng = np.random.default_rng(0)
    walk = np.clip(500 + np.cumsum(rng.integers(-2, 3, (2000, 8)), axis=0), 0, 999)
    windows = np.stack([walk[i : i + 65] for i in range(0, 1900, 65)])
    floor = step_change_floor([walk]).nll(windows)
    scores = {}
    for kind in ("learned", "smooth"):
        torch.manual_seed(0)
        generator = ChatEMGGenerator(model=preset("chatemg_tiny", value_embedding=kind))
        generator.network = ChatEMG(generator.model).eval()
        scores[kind] = generator.nll(windows)
    assert scores["learned"] == pytest.approx(math.log(1000), abs=0.05)
    assert scores["smooth"] < floor + 2.0 < scores["learned"]


def test_a_step_prior_starts_the_model_at_the_floor_of_its_training_chunks():
    rng = np.random.default_rng(1)
    walk = np.clip(500 + np.cumsum(rng.integers(-3, 4, (2000, 8)), axis=0), 0, 999)
    held_out = np.clip(300 + np.cumsum(rng.integers(-3, 4, (650, 8)), axis=0), 0, 999)
    windows = np.stack([held_out[i : i + 65] for i in range(0, 585, 65)])
    floor = step_change_floor([walk]).nll(windows)
    torch.manual_seed(0)
    generator = ChatEMGGenerator(model=preset("chatemg_tiny", step_prior=True))
    network = generator._build()
    generator._start_from(network, [walk])
    generator.network = network.eval()
    assert generator.nll(windows) == pytest.approx(floor, abs=0.02)  # its random head is small
    with torch.no_grad():
        network.head[0].weight.zero_()  # no latent: the prior alone, exactly the floor
    assert generator.nll(windows) == pytest.approx(floor, abs=1e-5)
    assert floor < math.log(1000) - 3  # a walk of small steps: far below a uniform guess


def _walks(changes: np.ndarray) -> list[np.ndarray]:
    """Chunks ``(T, 8)`` starting at 500 that move by ``changes`` ``(n, T - 1, 8)``."""
    start = np.full((len(changes), 1, 8), 500)
    return list(np.clip(np.concatenate([start, 500 + np.cumsum(changes, axis=1)], 1), 0, 999))


def _momentum_changes(n: int, length: int, phi: float, seed: int) -> np.ndarray:
    """Integer one-step changes whose lag-1 correlation is about ``phi`` (AR(1), rounded)."""
    rng = np.random.default_rng(seed)
    noise = rng.normal(0, 2, (n, length, 8))
    changes = np.zeros_like(noise)
    for t in range(1, length):
        changes[:, t] = phi * changes[:, t - 1] + noise[:, t]
    return np.rint(changes).astype(np.int64)


def test_momentum_floor_beats_the_histogram_on_changes_that_come_in_bursts():
    train = _walks(_momentum_changes(100, 300, 0.6, seed=1))
    held_out = _walks(_momentum_changes(30, 256, 0.6, seed=2))
    histogram = step_change_floor(train).nll(held_out)
    assert momentum_floor(train).nll(held_out) < histogram - 0.15


def test_momentum_floor_is_the_histogram_when_changes_are_independent():
    rng = np.random.default_rng(3)
    train = _walks(rng.integers(-3, 4, (100, 300, 8)))
    held_out = _walks(rng.integers(-3, 4, (30, 256, 8)))
    histogram = step_change_floor(train).nll(held_out)
    assert momentum_floor(train).nll(held_out) == pytest.approx(histogram, abs=0.01)
    assert histogram == pytest.approx(math.log(7), abs=0.02)  # seven equally likely changes


def test_momentum_floor_predicts_a_chunks_first_change_with_the_histogram():
    rng = np.random.default_rng(4)
    train = _walks(_momentum_changes(20, 200, 0.6, seed=5))
    pairs = [np.clip(500 + np.cumsum(rng.integers(-9, 10, (2, 8)), axis=0), 0, 999)]
    # two samples: one change, no previous one, so both floors score it alike
    assert momentum_floor(train).nll(pairs) == pytest.approx(step_change_floor(train).nll(pairs))
    edge = np.zeros((30, 8), dtype=np.int64)  # at the bottom of the range: stays a distribution
    assert 0 < momentum_floor(train).nll([edge]) < math.inf
    with pytest.raises(ValueError, match=r"must lie in 0\.\.999"):
        momentum_floor(train).nll([edge - 1])


def _scored_as_the_model_does(floor, windows: np.ndarray) -> float:
    """The momentum floor's cross-entropy on ``windows`` (N, T, 8) with the model's convention
    for the first prediction (its previous change counts as 0, model.previous_values)."""
    reach = (len(floor.log_probs) - 2) // 2
    last, following = windows[:, :-1], windows[:, 1:]
    previous = np.concatenate([last[:, :1], last[:, :-1]], axis=1)
    rows = np.clip(last - previous, -reach, reach) + reach
    scores = floor.log_probs[rows, following - last + 999] - floor.log_norm[rows, last]
    return -float(scores.mean())


def test_a_momentum_prior_starts_the_model_at_the_momentum_floor():
    train = _walks(_momentum_changes(40, 300, 0.6, seed=6))
    windows = np.stack(_walks(_momentum_changes(12, 64, 0.6, seed=7)))  # 65 steps each
    generator = ChatEMGGenerator(model=preset("chatemg_tiny", step_prior=True, momentum_reach=20))
    torch.manual_seed(0)
    network = generator._build()
    generator._start_from(network, train)
    generator.network = network.eval()
    with torch.no_grad():
        network.head[0].weight.zero_()  # no latent: the prior alone
    expected = _scored_as_the_model_does(momentum_floor(train), windows)
    assert generator.nll(windows) == pytest.approx(expected, abs=1e-4)
    assert generator.nll(windows) < step_change_floor(train).nll(list(windows)) - 0.15
