"""Channel rotations and flips, on torch tensors and numpy arrays."""

import numpy as np
import pytest
import torch

from chatemg.generators import flip_channels, rotate_channels


@pytest.mark.parametrize("make", [np.arange, torch.arange])
def test_rotation_r_puts_channel_r_first(make):
    x = make(8)
    assert list(rotate_channels(x, 3)) == [3, 4, 5, 6, 7, 0, 1, 2]
    assert list(rotate_channels(x, 0)) == list(range(8))
    assert list(rotate_channels(x, 8)) == list(range(8))


def test_rotations_compose_and_act_on_the_last_axis_only():
    x = torch.arange(2 * 5 * 8).reshape(2, 5, 8)
    torch.testing.assert_close(rotate_channels(rotate_channels(x, 2), 5), rotate_channels(x, 7))
    torch.testing.assert_close(rotate_channels(x, 1)[..., 0], x[..., 1])
    torch.testing.assert_close(rotate_channels(x, 1)[..., 7], x[..., 0])


@pytest.mark.parametrize("make", [np.arange, torch.arange])
def test_flip_reverses_the_channel_order(make):
    x = make(16).reshape(2, 8)
    assert list(flip_channels(x)[1]) == list(range(15, 7, -1))
    assert list(flip_channels(flip_channels(x))[0]) == list(range(8))
