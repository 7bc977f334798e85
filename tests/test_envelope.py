"""The raw-to-envelope recipe and the median filter, on inputs with known outputs."""

import numpy as np
import pytest

from chatemg.data.envelope import MedianFilter, MyoEnvelope, causal_moving_mean


def test_causal_moving_mean_averages_what_is_available_at_the_start():
    x = np.array([[2.0], [4.0], [6.0], [8.0]])
    np.testing.assert_allclose(causal_moving_mean(x, 2)[:, 0], [2.0, 3.0, 5.0, 7.0])
    np.testing.assert_allclose(causal_moving_mean(x, 10)[:, 0], [2.0, 3.0, 4.0, 5.0])


def test_recipe_on_a_hand_computed_example():
    # channel 0: mean 1 -> [-1, 3, -1, -1, -1, 1] -> |.| = [1, 3, 1, 1, 1, 1]
    # moving mean over 2: [1, 2, 2, 1, 1, 1]; odd indices: [2, 1, 1]; gain 11 -> [22, 11, 11]
    raw = np.zeros((6, 8), dtype=np.int16)
    raw[:, 0] = [0, 4, 0, 0, 0, 2]
    out = MyoEnvelope(window=2, gain=11)(raw)
    assert out.dtype == np.int16 and out.shape == (3, 8)
    np.testing.assert_array_equal(out[:, 0], [22, 11, 11])
    np.testing.assert_array_equal(out[:, 1:], 0)


def test_recipe_defaults_match_the_data_readme():
    assert MyoEnvelope().params() == {
        "remove_dc": True,
        "statistic": "mean",
        "window": 20,
        "decimation": 2,
        "phase": 1,
        "gain": 11.0,
    }


def test_rms_statistic_and_clipping():
    raw = np.tile(np.array([[100], [-100]], dtype=np.int16), (20, 8))
    rms = MyoEnvelope(statistic="rms", gain=1)(raw)
    np.testing.assert_array_equal(rms, 100)
    clipped = MyoEnvelope(gain=50)(raw)
    np.testing.assert_array_equal(clipped, 999)


def test_invalid_recipe_parameters_are_rejected():
    with pytest.raises(ValueError, match="statistic must be 'mean' or 'rms', got 'median'"):
        MyoEnvelope(statistic="median")
    with pytest.raises(ValueError, match="0 <= phase < decimation"):
        MyoEnvelope(decimation=2, phase=2)


def test_median_filter_removes_a_spike_and_keeps_edges_with_nearest():
    x = np.full((20, 8), 50)
    x[10] = 900
    out = MedianFilter(9)(x)
    np.testing.assert_array_equal(out, 50)


def test_median_filter_zero_edges_match_scipy_medfilt():
    from scipy.signal import medfilt

    rng = np.random.default_rng(0)
    x = rng.integers(0, 999, size=(50, 8))
    expected = medfilt(x.astype(float), kernel_size=(9, 1))
    np.testing.assert_array_equal(MedianFilter(9, edge="zeros")(x), expected)
    assert MedianFilter(9, edge="nearest")(x)[0, 0] != 0


def test_median_filter_clips_before_filtering():
    x = np.full((9, 8), 1500)
    np.testing.assert_array_equal(MedianFilter(9)(x), 999)
    with pytest.raises(ValueError, match="positive odd integer, got 8"):
        MedianFilter(8)
