"""The Myo Armband Dataset reader, on a fixture in its layout and on the shared recordings."""

import numpy as np
import pytest

from chatemg.data.myoarmband import read_myoarmband
from chatemg.errors import DataError
from chatemg.intents import Intent
from chatemg.protocol.windows import intent_chunks


def test_reads_from_the_clone_root_or_from_the_part(myoarmband_root):
    from_root = read_myoarmband(myoarmband_root)
    from_part = read_myoarmband(myoarmband_root / "EvaluationDataset")
    assert (
        from_root.ids
        == from_part.ids
        == (
            "EvaluationDataset/Female0/Test0",
            "EvaluationDataset/Female0/training0",
            "EvaluationDataset/Male0/Test0",
            "EvaluationDataset/Male0/training0",
        )
    )
    table = from_root.description
    assert set(table["condition"]) == {"training0", "Test0"} and set(table["session"]) == {"1"}
    assert set(table["subject"]) == {"EvaluationDataset/Female0", "EvaluationDataset/Male0"}


def test_pretraining_part_reads_alongside(myoarmband_root):
    (myoarmband_root / "EvaluationDataset").rename(myoarmband_root / "PreTrainingDataset")
    recordings = read_myoarmband(myoarmband_root)
    assert all(r.subject.startswith("PreTrainingDataset/") for r in recordings)


def test_stitched_cycles_are_motions_in_the_papers_order(myoarmband_root):
    rec = read_myoarmband(myoarmband_root)[0]
    assert rec.n_motions == 2 and rec.meta["stitched"] is True
    assert rec.meta["motion_order"] == "open -> relax -> close"
    # 1000 raw samples at 200 Hz -> 500 envelope samples per file, each file laid out whole
    start, stop = rec.motions[0]
    assert (start, stop) == (0, 500 + 500 + 500)
    runs = [int(v) for v in rec.labels[[0, 500, 1000]]]
    assert runs == [Intent.OPEN, Intent.RELAX, Intent.CLOSE]
    assert rec.spans == rec.motions
    assert [s.capture for s in rec.segments[:3]] == ["classe_6.dat", "classe_0.dat", "classe_5.dat"]
    assert rec.meta["conversion"]["envelope"]["gain"] == 11.0


def test_every_intent_has_single_intent_windows_and_no_sample_repeats(myoarmband_root):
    from chatemg.protocol.windows import WindowSpec, extract_windows

    rec = read_myoarmband(myoarmband_root)[0]
    pure = extract_windows(rec, rec.motions, WindowSpec(256, 8, single_intent=True))
    # per 500-sample file (245 window starts inside it at stride 8): 31 pure windows, 2 motions
    assert np.bincount(pure.y, minlength=3).tolist() == [62, 62, 62]
    used = sorted((s.capture, s.offset, s.stop - s.start) for s in rec.segments)
    assert len(used) == len(set(used)) and all(offset == 0 for _, offset, _ in used)


def test_unstitched_layout_forbids_windows_across_files(myoarmband_root):
    rec = read_myoarmband(myoarmband_root, stitch=False)[0]
    assert rec.spans == tuple((s.start, s.stop) for s in rec.segments)


def test_each_rest_file_is_one_generator_chunk(myoarmband_root):
    rec = read_myoarmband(myoarmband_root)[0]
    relax = intent_chunks(rec, Intent.RELAX)
    assert [len(c) for c in relax] == [500, 500]  # one whole rest file per cycle
    assert [len(c) for c in intent_chunks(rec, Intent.OPEN)] == [500, 500]


def test_truncated_dat_is_named(myoarmband_root):
    path = myoarmband_root / "EvaluationDataset" / "Male0" / "Test0" / "classe_6.dat"
    path.write_bytes(path.read_bytes()[:-3])
    with pytest.raises(DataError, match="not a multiple of 16") as info:
        read_myoarmband(myoarmband_root)
    assert str(path) in str(info.value)


def test_values_outside_int8_are_named(myoarmband_root):
    path = myoarmband_root / "EvaluationDataset" / "Male0" / "Test0" / "classe_5.dat"
    np.full((100, 8), 300, dtype="<i2").tofile(path)
    with pytest.raises(DataError, match="outside the Myo's int8 range"):
        read_myoarmband(myoarmband_root)


def test_block_without_a_complete_cycle(myoarmband_root):
    block = myoarmband_root / "EvaluationDataset" / "Male0" / "Test0"
    for i in (5, 12):  # both close files
        (block / f"classe_{i}.dat").unlink()
    with pytest.raises(DataError, match="no complete motion"):
        read_myoarmband(myoarmband_root)


def test_missing_and_empty_roots(tmp_path):
    with pytest.raises(DataError, match="does not exist"):
        read_myoarmband(tmp_path / "missing")
    with pytest.raises(DataError, match="Myo Armband layout"):
        read_myoarmband(tmp_path)


@pytest.mark.realdata
def test_shared_myoarmband_has_54_recordings_of_4_motions(shared_data):
    recordings = read_myoarmband(shared_data / "myoarmband")
    table = recordings.description
    assert len(recordings) == 54 and table["subject"].nunique() == 18
    assert set(table["n_motions"]) == {4}
    env = np.concatenate([r.envelope for r in recordings])
    labels = np.concatenate([r.labels for r in recordings])
    # docs/data.md's envelope calibration: rest ~13, open ~95, close ~92, 99.9th pct ~700
    assert 8 <= np.median(env[labels == Intent.RELAX]) <= 20
    assert 70 <= np.median(env[labels == Intent.OPEN]) <= 120
    assert 70 <= np.median(env[labels == Intent.CLOSE]) <= 120
    assert 550 <= np.percentile(env, 99.9) <= 850
