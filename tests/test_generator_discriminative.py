"""The discriminative score: near 0.5 for one set against itself, near 1 for a shifted copy."""

import numpy as np
import pytest

from chatemg.generators.scoring.discriminative import (
    THRESHOLD,
    control_features,
    discriminative_accuracy,
    discriminative_floor,
    scorable,
)

PROMPT = 30


def envelopes(n: int, seed: int, length: int = 90) -> np.ndarray:
    """``n`` envelope-like windows ``(n, length, 8)``: random walks around a level near 300."""
    rng = np.random.default_rng(seed)
    start = rng.normal(300, 20, size=(n, 1, 8))
    walk = np.cumsum(rng.normal(0, 3, size=(n, length, 8)), axis=1)
    return np.clip(np.rint(start + walk), 0, 999).astype(np.int16)


def test_the_features_count_swings_above_the_threshold_only():
    window = np.full((1, PROMPT + 40, 8), 500, dtype=np.int16)
    window[0, PROMPT::2] += 10  # the generated steps swing 510, 500, 510, ... (steps of 10)
    features = control_features(window, PROMPT)
    mav, wl, zc, ssc = (features[0, k * 8 : (k + 1) * 8] for k in range(4))
    np.testing.assert_allclose(mav, 5 / 999)  # |x - mean| = 5 everywhere
    np.testing.assert_allclose(wl, 10 / 999)
    np.testing.assert_allclose(zc, 1.0)  # every step crosses the mean
    np.testing.assert_allclose(ssc, 1.0)  # every inner step turns
    assert features.shape == (1, 4 * 8 + 8 * 20)  # 40 steps, every 2nd: at most RAW_STEPS
    wobble = np.full_like(window, 500)
    wobble[0, PROMPT::2] += int(THRESHOLD) - 1  # a rounding wobble: no crossing, no turn
    assert not control_features(wobble, PROMPT)[0, 16:32].any()
    flat = np.full_like(window, 500)
    assert not control_features(flat, PROMPT)[0, :32].any()


def test_two_halves_of_one_set_are_near_chance():
    floor = discriminative_floor(envelopes(240, seed=0), PROMPT, seed=0)
    assert floor.n == 240
    assert abs(floor.accuracy - 0.5) < 0.1  # sd of the accuracy at n = 240: 0.03
    assert floor.ci_low < 0.5 < floor.ci_high


def test_a_shifted_copy_is_told_apart():
    real = envelopes(120, seed=1)
    shifted = real + np.int16(200)
    found = discriminative_accuracy(real, shifted, PROMPT, seed=0)
    assert found.accuracy > 0.95 and found.n == 240
    assert found.ci_low <= found.accuracy <= found.ci_high <= 1.0


def test_the_score_ranks_a_generator_by_how_much_of_its_output_differs():
    """Random walks of half the real step size (issue 28's diagnosis of ChatEMG's samples):
    all of them are told apart; a generator whose windows are half of them and half real-like
    lands between that and chance, its interval clear of both."""
    real, like_real = envelopes(150, seed=3), envelopes(75, seed=4)
    rng = np.random.default_rng(2)
    start = rng.normal(300, 20, size=(150, 1, 8))
    small = np.clip(np.rint(start + np.cumsum(rng.normal(0, 1.5, (150, 90, 8)), 1)), 0, 999)
    small = small.astype(np.int16)
    worst = discriminative_accuracy(real, small, PROMPT, seed=0)
    half = discriminative_accuracy(real, np.concatenate([like_real, small[:75]]), PROMPT, seed=0)
    assert worst.accuracy > 0.95
    assert 0.5 < half.ci_low < half.accuracy < half.ci_high < worst.accuracy


def test_unequal_sets_are_cut_to_the_smaller_one_and_a_seed_fixes_the_score(
    few_discriminative_trees,
):
    # what is asserted (the count, a seed's repeat, seeds differing) holds for any forest size
    real, synthetic = envelopes(60, seed=4), envelopes(200, seed=5)
    first = discriminative_accuracy(real, synthetic, PROMPT, seed=7)
    assert first.n == 120  # 60 of each: chance is 0.5
    assert discriminative_accuracy(real, synthetic, PROMPT, seed=7) == first
    others = {discriminative_accuracy(real, synthetic, PROMPT, seed=s).accuracy for s in range(4)}
    assert len(others) > 1  # the seed draws the windows, the folds and the forest


def test_with_groups_a_fold_holds_out_whole_groups():
    """Windows of one group share a level (as a recording's do); scored with their groups, a
    window is never judged by its group's other windows: two halves of every group read about
    0.5, and what differs in every group (the step size) is still seen."""
    groups = np.repeat(np.arange(8), 25)
    level = (groups * 40).astype(np.int16)[:, None, None]
    real = envelopes(200, seed=6) + level
    grouped = discriminative_floor(real, PROMPT, seed=0, groups=groups)
    assert grouped.n == 192 and abs(grouped.accuracy - 0.5) < 0.12
    rng = np.random.default_rng(7)
    small = 300 + level + np.rint(np.cumsum(rng.normal(0, 1.5, real.shape), axis=1))
    found = discriminative_accuracy(real, small.astype(np.int16), PROMPT, 0, groups, groups)
    assert found.accuracy > 0.9


def test_too_few_windows_is_an_error():
    assert scorable(np.array([5])) and scorable(np.array([1, 1])) and not scorable(np.array([4]))
    with pytest.raises(ValueError, match="need >= 5"):
        discriminative_accuracy(envelopes(4, seed=0), envelopes(10, seed=1), PROMPT, seed=0)
