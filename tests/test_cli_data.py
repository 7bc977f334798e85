"""``chatemg-data``: what users run first, on the simulator, fixtures and the shared data.

The command runs in this process (its ``main``, as the entry point calls it) and once as the
real process a shell starts, for the contract of exit status 2 in one line: a new interpreter
per call spent seconds importing what this one already holds.
"""

import json
import subprocess
import sys

import pytest


def test_inspect_simulated_without_a_root(chatemg_data):
    result = chatemg_data("inspect", "simulated")
    assert result.returncode == 0, result.stderr
    assert result.stdout.splitlines()[-1] == "60 simulated recordings, 5 subjects"


def test_inspect_json_schema(myoarmband_root, chatemg_data):
    result = chatemg_data("inspect", "myoarmband", str(myoarmband_root), "--json")
    assert result.returncode == 0, result.stderr
    data = json.loads(result.stdout)
    assert data["simulated"] is False
    first = data["recordings"][0]
    assert set(first) == {
        "id",
        "subject",
        "session",
        "condition",
        "n_samples",
        "n_motions",
        "samples_per_intent",
        "pure_windows",
    }
    assert set(first["samples_per_intent"]) == {"relax", "open", "close"}
    # 500-sample files laid out whole, 2 motions: 31 single-intent windows per file and intent
    assert first["pure_windows"] == {"relax": 62, "open": 62, "close": 62}


def test_folds_lists_each_fold(ciil_root, chatemg_data):
    result = chatemg_data("folds", "ciil", str(ciil_root), "--scenario", "subject")
    assert result.returncode == 0, result.stderr
    assert result.stdout.splitlines()[0].startswith("subject/subject=subject0: 2 training")


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("inspect", "myoarmband", "/nonexistent/x"), "/nonexistent/x: folder does not exist"),
        (("inspect", "ciil"), "needs a root folder"),
        (("inspect", "simulated", "--no-stitch"), "no stitched motions"),
        (("folds", "myoarmband", "{root}", "--scenario", "session"), "no 'session' scenario"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(myoarmband_root, chatemg_data, args, message):
    result = chatemg_data(*(a.format(root=myoarmband_root) for a in args))
    assert result.returncode == 2
    assert message in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1 and "Traceback" not in result.stderr


def test_truncated_file_through_the_cli(myoarmband_root):
    path = myoarmband_root / "EvaluationDataset" / "Female0" / "training0" / "classe_13.dat"
    path.write_bytes(path.read_bytes()[:-1])
    result = subprocess.run(
        [sys.executable, "-m", "chatemg.cli.data", "inspect", "myoarmband", str(myoarmband_root)],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert result.returncode == 2 and f"{path}: size" in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1 and "Traceback" not in result.stderr


@pytest.mark.realdata
def test_inspect_shared_recordings(shared_data, chatemg_data):
    myo = json.loads(
        chatemg_data("inspect", "myoarmband", str(shared_data / "myoarmband"), "--json").stdout
    )["recordings"]
    assert len(myo) == 54 and {r["n_motions"] for r in myo} == {4}
    ciil = json.loads(chatemg_data("inspect", "ciil", str(shared_data / "ciil"), "--json").stdout)[
        "recordings"
    ]
    training = [r for r in ciil if r["condition"] == "training"]
    trials = [r for r in ciil if r["condition"] != "training"]
    assert len(training) == 21 and {r["n_motions"] for r in training} == {5}
    by_id = {r["id"]: r["n_motions"] for r in trials}
    assert all(n == 2 for i, n in by_id.items() if not i.endswith("trial_0"))
    assert len(by_id) == 84 + 2
    for row in myo + ciil:  # every shared recording has single-intent windows of every intent
        assert set(row["pure_windows"]) == {"relax", "open", "close"}
        assert min(row["pure_windows"].values()) > 0, row
