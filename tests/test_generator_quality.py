"""NRMSE over the generated part and the persistence baseline, on hand-computed arrays."""

import math

import numpy as np
import pytest

from chatemg.generators import nrmse, persistence_forecast


def test_nrmse_scores_only_the_generated_part_per_window():
    real = np.zeros((2, 10, 8))
    generated = np.zeros((2, 10, 8))
    generated[:, :4] = 500.0  # inside the prompt: ignored
    generated[0, 4:] = 99.9  # window 0 off by 10% of the range, window 1 exact
    np.testing.assert_allclose(nrmse(real, generated, prompt_length=4), [0.1, 0.0])
    # per window then averaged (0.05), not the RMSE of both windows pooled (0.0707)
    assert nrmse(real, generated, prompt_length=4).mean() == pytest.approx(0.05)


def test_nrmse_normaliser_and_single_window():
    real = np.zeros((6, 2))
    generated = np.full((6, 2), 3.0)
    np.testing.assert_allclose(nrmse(real, generated, prompt_length=2, value_range=30.0), [0.1])


def test_nrmse_refuses_mismatched_shapes_and_empty_generation():
    with pytest.raises(ValueError, match="differ in shape"):
        nrmse(np.zeros((1, 5, 8)), np.zeros((1, 6, 8)), prompt_length=2)
    with pytest.raises(ValueError, match="no generated steps"):
        nrmse(np.zeros((1, 5, 8)), np.zeros((1, 5, 8)), prompt_length=5)


def test_persistence_repeats_the_last_prompt_step():
    windows = np.arange(2 * 6 * 3).reshape(2, 6, 3)
    forecast = persistence_forecast(windows, prompt_length=4)
    np.testing.assert_array_equal(forecast[:, :4], windows[:, :4])
    np.testing.assert_array_equal(forecast[:, 4:], windows[:, [3, 3]])
    assert windows[0, 5, 0] == 15  # the input is left alone


def test_persistence_nrmse_on_a_ramp():
    ramp = np.repeat(np.arange(10.0)[:, None], 8, axis=1)[None]  # value t at step t
    forecast = persistence_forecast(ramp, prompt_length=5)  # 4 from step 5 on: errors 1..5
    assert nrmse(ramp, forecast, prompt_length=5)[0] == pytest.approx(math.sqrt(11) / 999)
    flat = np.full((1, 10, 8), 7.0)
    assert nrmse(flat, persistence_forecast(flat, 5), prompt_length=5)[0] == 0.0
