"""The authors'-format CSV reader: a realistic recording, manifests, and every bad input."""

import json

import numpy as np
import pandas as pd
import pytest

from chatemg.data.chatemg_csv import DataWarning, read_chatemg_csv
from chatemg.errors import DataError

from builders import envelope_for, protocol_labels, write_authors_csv


@pytest.fixture
def recording_csv(tmp_path):
    labels = protocol_labels()
    return write_authors_csv(tmp_path / "P1" / "rec1.csv", labels, envelope_for(labels)), labels


def test_a_61_second_recording_has_three_motions_and_the_right_counts(recording_csv):
    path, labels = recording_csv
    recordings = read_chatemg_csv(path.parent.parent)
    assert len(recordings) == 1
    rec = recordings[0]
    assert labels.size == 6100
    assert (rec.id, rec.subject, rec.session, rec.condition) == (
        "P1/rec1",
        "P1",
        "unknown",
        "unknown",
    )
    assert rec.n_motions == 3
    assert rec.samples_per_intent() == {"relax": 3100, "open": 1500, "close": 1500}
    assert rec.envelope.shape == (6100, 8) and rec.envelope.dtype == np.int16
    assert rec.spans == ((0, 6100),)
    # first motion: initial relax, open, relax, close, then half of the following relax
    assert rec.motions[0] == (0, 400 + 500 + 450 + 500 + 225)


def test_median_filter_is_applied(recording_csv):
    path, _ = recording_csv
    table = pd.read_csv(path, index_col=0)
    table.loc[100, "emg0"] = 990  # a single-sample spike inside a relax segment
    table.to_csv(path)
    rec = read_chatemg_csv(path)[0]
    assert rec.envelope[100, 0] < 40


def test_manifest_sets_subject_session_condition(tmp_path):
    labels = protocol_labels()
    for name in ("a.csv", "b.csv"):
        write_authors_csv(tmp_path / "data" / name, labels, envelope_for(labels))
    pd.DataFrame(
        {
            "path": ["a.csv", "b.csv"],
            "subject": ["S9", "S9"],
            "session": ["1", "2"],
            "condition": ["A", "A"],
        }
    ).to_csv(tmp_path / "data" / "recordings.csv", index=False)
    recordings = read_chatemg_csv(tmp_path / "data")
    table = recordings.description
    assert list(table["session"]) == ["1", "2"] and set(table["subject"]) == {"S9"}
    assert len(recordings.select(session=2)) == 1


def test_unknown_columns_are_ignored(tmp_path):
    labels = protocol_labels()
    path = write_authors_csv(
        tmp_path / "x.csv", labels, envelope_for(labels), motor_position=np.arange(labels.size)
    )
    assert read_chatemg_csv(path)[0].n_motions == 3


def test_out_of_range_values_are_clipped_with_a_warning(tmp_path):
    labels = protocol_labels()
    emg = envelope_for(labels)
    emg[:, 3] = 1500
    path = write_authors_csv(tmp_path / "x.csv", labels, emg)
    with pytest.warns(DataWarning, match="x.csv.*clipped"):
        rec = read_chatemg_csv(path)[0]
    assert rec.envelope[:, 3].max() == 999


def _bad(tmp_path, mutate):
    labels = protocol_labels()
    table = pd.read_csv(
        write_authors_csv(tmp_path / "bad.csv", labels, envelope_for(labels)), index_col=0
    )
    mutate(table).to_csv(tmp_path / "bad.csv")
    return tmp_path / "bad.csv"


@pytest.mark.parametrize(
    ("mutate", "message"),
    [
        (lambda t: t.drop(columns="gt"), "no 'gt'"),
        (lambda t: t.drop(columns="emg7"), "lacks emg7"),
        (
            lambda t: t.assign(emg2=t["emg2"].astype(object).where(t.index != 5, "x")),
            "column 'emg2' has 1 non-numeric",
        ),
        (
            lambda t: t.assign(emg1=t["emg1"].where(t.index != 7, np.nan)),
            "column 'emg1' has 1 non-numeric or missing",
        ),
        (lambda t: t.assign(gt=t["gt"].where(t.index != 9, 4)), "unknown label codes"),
        (lambda t: t.assign(gt=t["gt"].where(t["gt"] != 2, 0)), "no complete"),
    ],
)
def test_bad_csv_names_the_file_and_the_problem(tmp_path, mutate, message):
    path = _bad(tmp_path, mutate)
    with pytest.raises(DataError, match=message) as info:
        read_chatemg_csv(path)
    assert str(info.value).startswith(str(path))


def test_missing_and_empty_folders(tmp_path):
    with pytest.raises(DataError, match="does not exist"):
        read_chatemg_csv(tmp_path / "nope")
    (tmp_path / "empty").mkdir()
    with pytest.raises(DataError, match="no recording CSV"):
        read_chatemg_csv(tmp_path / "empty")


def test_manifest_errors(tmp_path):
    (tmp_path / "recordings.csv").write_text("path,subject\nx.csv,S1\n")
    with pytest.raises(DataError, match="lacks column"):
        read_chatemg_csv(tmp_path)
    (tmp_path / "recordings.csv").write_text("path,subject,session,condition\nx.csv,S1,1,A\n")
    with pytest.raises(DataError, match=r"'x\.csv' does not exist"):
        read_chatemg_csv(tmp_path)


def test_cli_inspect_json(recording_csv, chatemg_data):
    path, _ = recording_csv
    result = chatemg_data("inspect", "chatemg_csv", str(path.parent.parent), "--json")
    assert result.returncode == 0, result.stderr
    data = json.loads(result.stdout)
    (recording,) = data["recordings"]
    pure = recording.pop("pure_windows")  # counted against the layout in test_windows
    assert set(pure) == {"relax", "open", "close"} and min(pure.values()) > 0
    assert [recording] == [
        {
            "id": "P1/rec1",
            "subject": "P1",
            "session": "unknown",
            "condition": "unknown",
            "n_samples": 6100,
            "n_motions": 3,
            "samples_per_intent": {"relax": 3100, "open": 1500, "close": 1500},
        }
    ]


def test_cli_bad_input_is_one_line_exit_2(tmp_path, chatemg_data):
    path = _bad(tmp_path, lambda t: t.drop(columns="gt"))
    result = chatemg_data("inspect", "chatemg_csv", str(path))
    assert result.returncode == 2
    assert result.stderr.strip().count("\n") == 0 and "Traceback" not in result.stderr
    assert str(path) in result.stderr and "gt" in result.stderr
