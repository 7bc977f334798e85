"""The CIIL ElectrodeShift reader, on a fixture in its layout and on the shared recordings."""

import numpy as np
import pytest

from chatemg.data.ciil import read_ciil
from chatemg.errors import DataError


def test_reads_from_the_clone_or_from_electrode_shift(ciil_root):
    from_clone = read_ciil(ciil_root.parent)
    from_folder = read_ciil(ciil_root)
    assert (
        from_clone.ids
        == from_folder.ids
        == ("subject0/training", "subject0/trial_1", "subject1/training", "subject1/trial_1")
    )
    table = from_clone.description
    assert list(table["session"]) == ["1", "2", "1", "2"]
    assert list(table["n_motions"]) == [3, 2, 3, 2]


def test_rep_layout(ciil_root):
    rec = read_ciil(ciil_root)[1]
    # 600 raw rows at 200 Hz -> 300 samples per file, laid out whole: open, rest, close
    assert rec.motions == ((0, 900), (900, 1800))
    assert [s.capture for s in rec.segments[:3]] == ["R_0_C_1.csv", "R_0_C_2.csv", "R_0_C_0.csv"]


def test_wrong_column_count_and_non_numeric(ciil_root):
    path = ciil_root / "subject1" / "trial_1" / "R_1_C_0.csv"
    path.write_text("1,2,3\n4,5,6\n")
    with pytest.raises(DataError, match="expected 8 columns, got 3") as info:
        read_ciil(ciil_root)
    assert str(path) in str(info.value)
    path.write_text("1,2,3,4,5,6,7,8\n1,2,3,4,x,6,7,8\n")
    with pytest.raises(DataError, match="row 2, column 4"):
        read_ciil(ciil_root)


def test_missing_and_empty_roots(tmp_path):
    with pytest.raises(DataError, match="does not exist"):
        read_ciil(tmp_path / "missing")
    with pytest.raises(DataError, match="CIIL layout"):
        read_ciil(tmp_path)


@pytest.mark.realdata
def test_shared_ciil_training_has_5_motions_and_trials_2(shared_data):
    recordings = read_ciil(shared_data / "ciil")
    training = recordings.select(condition="training")
    trials = recordings.select(condition=[f"trial_{t}" for t in range(1, 5)])
    assert len(training) == 21 and set(training.description["n_motions"]) == {5}
    assert len(trials) == 84 and set(trials.description["n_motions"]) == {2}
    env = np.concatenate([r.envelope for r in recordings])
    assert 8 <= np.median(env[np.concatenate([r.labels for r in recordings]) == 0]) <= 20


def test_folder_without_a_complete_rep(ciil_root):
    folder = ciil_root / "subject0" / "trial_1"
    for rep in (0, 1):
        (folder / f"R_{rep}_C_1.csv").unlink()  # both open files
    with pytest.raises(DataError, match="no complete motion") as info:
        read_ciil(ciil_root)
    assert str(folder) in str(info.value)
