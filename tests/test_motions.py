"""Motions found from labels of continuous recordings."""

import numpy as np

from chatemg.data.motions import find_motions, label_runs

R, OPEN, C = 0, 1, 2


def labels(*runs: tuple[int, int]) -> np.ndarray:
    return np.concatenate([np.full(n, v) for v, n in runs])


def test_label_runs():
    assert label_runs(np.array([0, 0, 1, 1, 1, 0])) == [(0, 0, 2), (1, 2, 5), (0, 5, 6)]
    assert label_runs(np.array([])) == []


def test_three_motions_split_in_the_middle_of_the_relax_between_them():
    y = labels((R, 10), (OPEN, 5), (R, 4), (C, 5), (R, 6), (OPEN, 5), (R, 4), (C, 5), (R, 10))
    # first motion's close ends at 24, the next open starts at 30 -> edge 27
    assert find_motions(y) == ((0, 27), (27, y.size))


def test_no_complete_motion():
    assert find_motions(labels((R, 10), (OPEN, 5), (R, 10))) == ()
    assert find_motions(labels((R, 10))) == ()


def test_trailing_incomplete_motion_is_left_out():
    y = labels((R, 10), (OPEN, 5), (R, 4), (C, 5), (R, 6), (OPEN, 5), (R, 10))
    assert find_motions(y) == ((0, 27),)


def test_close_first_also_completes_a_motion():
    y = labels((R, 2), (C, 3), (R, 2), (OPEN, 3), (R, 2))
    assert find_motions(y) == ((0, y.size),)
