"""The recording model's invariants and the collection's description table."""

import numpy as np
import pytest

from chatemg.recording import Recording, RecordingSet, Segment


def rec(rec_id="a", subject="s1", simulated=False, **changes) -> Recording:
    n = 40
    fields = dict(
        id=rec_id,
        dataset="test",
        subject=subject,
        session="1",
        condition="A",
        envelope=np.zeros((n, 8), dtype=np.int16),
        labels=np.zeros(n, dtype=np.int8),
        motions=((0, n),),
        segments=(Segment(0, n, "f", 0),),
        spans=((0, n),),
        simulated=simulated,
        meta={"block": "b1", "n": np.int64(3), "nested": {"skipped": True}},
    )
    fields.update(changes)
    return Recording(**fields)


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"envelope": np.zeros((40, 7), dtype=np.int16)}, "must be"),
        ({"envelope": np.full((40, 8), 1000, dtype=np.int16)}, "0..999"),
        ({"envelope": np.zeros((40, 8))}, "integers"),
        ({"labels": np.full(40, 5, dtype=np.int8)}, "unknown label"),
        ({"spans": ((0, 20),)}, "spans cover 20"),
        ({"segments": (Segment(0, 20, "f", 0), Segment(25, 40, "g", 0))}, "tile"),
        ({"spans": ((0, 10), (10, 40))}, "segment boundary"),
        ({"motions": ()}, "at least one"),
        ({"motions": ((0, 30), (20, 40))}, "disjoint"),
    ],
)
def test_invalid_recordings_are_rejected(changes, message):
    with pytest.raises(ValueError, match=message):
        rec(**changes)


def test_description_and_select():
    recordings = RecordingSet([rec("a"), rec("b", subject="s2"), rec("c", subject="s2")])
    table = recordings.description
    assert list(table["id"]) == ["a", "b", "c"]
    assert "block" in table.columns and "nested" not in table.columns
    assert table["n"].tolist() == [3, 3, 3]
    assert recordings.select(subject="s2").ids == ("b", "c")
    assert recordings.select(subject=["s1", "s2"], session=1).ids == ("a", "b", "c")
    assert recordings["b"].subject == "s2" and "c" in recordings
    with pytest.raises(KeyError, match="no metadata column"):
        recordings.select(arm="left")


def test_sets_refuse_duplicates_and_mixing_simulated_with_real():
    with pytest.raises(ValueError, match="duplicate"):
        RecordingSet([rec("a"), rec("a")])
    with pytest.raises(ValueError, match="mixed"):
        RecordingSet([rec("a"), rec("b", simulated=True)])
    assert RecordingSet([rec("a", simulated=True)]).simulated
