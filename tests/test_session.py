"""The one-session protocol: chatemg-adapt -> bundle -> chatemg-infer, and their pieces."""

import json
import re
import subprocess
import sys

import mlflow
import numpy as np
import pandas as pd
import pytest

from chatemg.classifiers.linear import LDAClassifier
from chatemg.cli.adapt import main as adapt_main
from chatemg.cli.export import main as export_main
from chatemg.cli.infer import main as infer_main
from chatemg.data.datasets import read_dataset
from chatemg.intents import Intent
from chatemg.session.bundle import Bundle, BundleError
from chatemg.session.export_spec import lda_predict
from chatemg.session.patient_metrics import patient_metrics
from chatemg.session.stream import orthosis_state, replay

from builders import envelope_for, protocol_labels


@pytest.fixture(scope="module")
def trained_run(smoke_sweep):
    """The smoke sweep's synthetic LDA job, whose tiny generators are in its store."""
    folder, result = smoke_sweep
    assert result.returncode == 0, result.stderr[-3000:]
    mlflow.set_tracking_uri(f"sqlite:///{folder}/m.db")
    runs = mlflow.search_runs(
        experiment_names=["chatemg"], filter_string="tags.mlflow.runName LIKE '%synthetic%/lda'"
    )
    (run_id,) = runs["run_id"]
    return folder, run_id


@pytest.fixture
def bundle(tmp_path):
    labels = protocol_labels()
    envelope = envelope_for(labels).astype(np.int16)
    rng = np.random.default_rng(0)
    starts = rng.integers(0, len(labels) - 64, 300)
    x = np.stack([envelope[s : s + 64] for s in starts])
    y = labels[starts + 63]
    classifier = LDAClassifier().fit(x, y)
    return Bundle(classifier, "lda", 64, {"recipe": "test"}), envelope, labels


def test_the_orthosis_rule():
    assert orthosis_state(Intent.CLOSE, Intent.RELAX) == Intent.CLOSE
    assert orthosis_state(Intent.CLOSE, Intent.OPEN) == Intent.OPEN
    assert orthosis_state(Intent.OPEN, Intent.CLOSE) == Intent.CLOSE
    assert orthosis_state(Intent.RELAX, Intent.RELAX) == Intent.RELAX


def test_streaming_predictions_equal_batch_predictions(bundle):
    bundle, envelope, labels = bundle
    result = replay(bundle, envelope, labels, every=5)
    steps = result.predictions["step"].to_numpy()
    windows = np.stack([envelope[s - 63 : s + 1] for s in steps])
    np.testing.assert_array_equal(result.predictions["intent"], bundle.predict(windows))
    assert steps[0] == 63 and np.all(np.diff(steps) == 5)
    states, state = [], Intent.RELAX
    for intent in result.predictions["intent"]:
        state = orthosis_state(state, Intent(intent))
        states.append(int(state))
    assert list(result.predictions["state"]) == states
    assert 0 <= result.accuracy <= 1 and result.latency_ms()["median"] > 0


@pytest.mark.slow
def test_a_bundle_round_trips_into_a_fresh_process(bundle, tmp_path):
    bundle, envelope, _ = bundle
    bundle.save(tmp_path / "b")
    windows = np.stack([envelope[s : s + 64] for s in range(0, 3000, 97)])
    np.save(tmp_path / "w.npy", windows)
    script = (
        "import sys, numpy as np\n"
        "from chatemg.session.bundle import Bundle\n"
        "b = Bundle.load(sys.argv[1])\n"
        "print(','.join(map(str, b.predict(np.load(sys.argv[2])))))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", script, str(tmp_path / "b"), str(tmp_path / "w.npy")],
        capture_output=True, text=True, check=True,
    ).stdout.strip()  # fmt: skip
    assert out == ",".join(map(str, bundle.predict(windows)))
    loaded = Bundle.load(tmp_path / "b")
    assert loaded.window_length == 64 and loaded.labels == {0: "relax", 1: "open", 2: "close"}


@pytest.mark.parametrize(
    ("envelope", "message"),
    [
        (np.zeros((500, 6), dtype=np.int16), "must have 8 channels"),
        (np.zeros((30, 8), dtype=np.int16), "fewer than one window of 64"),
    ],
    ids=["wrong-channel-count", "too-short"],
)
def test_streams_a_bundle_cannot_take(bundle, envelope, message):
    with pytest.raises(BundleError, match=message):
        replay(bundle[0], envelope)


def adapt_run_ids() -> list[str]:
    """The runs of the ``chatemg-adapt`` experiment in the current tracking store."""
    if mlflow.get_experiment_by_name("chatemg-adapt") is None:
        return []
    return list(mlflow.search_runs(experiment_names=["chatemg-adapt"])["run_id"])


def test_adapt_then_infer_end_to_end(trained_run, csv_root, tmp_path, capsys):
    """No window flags: the smoke run's 64-step windows and 38-step prompts come from its
    params (the paper's 256 would not fit its generators' 64-step context)."""
    folder, run_id = trained_run
    mlflow.set_tracking_uri(f"sqlite:///{folder}/m.db")
    earlier = set(adapt_run_ids())  # other tests adapt from the same run
    recording = csv_root / "P01" / "rec1.csv"
    args = [str(recording), "--run-id", run_id, "--tracking-uri", f"sqlite:///{folder}/m.db",
            "--n-synthetic", "20", "--out", str(tmp_path / "bundle")]  # fmt: skip
    assert adapt_main(args) == 0, capsys.readouterr().err
    printed = capsys.readouterr().out
    assert "60 synthetic windows" in printed and "generate" in printed
    assert "?workflowType=machine_learning" in printed.splitlines()[-1]
    meta = json.loads((tmp_path / "bundle" / "bundle.json").read_text())
    assert meta["summary"]["synthetic_windows"] == 60 and meta["generators"]["run_id"] == run_id
    assert meta["window_length"] == 64 and meta["summary"]["prompt_length"] == 38
    assert set(meta["summary"]["seconds"]) == {"load", "support", "generate", "train", "total"}
    adapt_runs = mlflow.search_runs(experiment_names=["chatemg-adapt"])
    this = adapt_runs[~adapt_runs["run_id"].isin(earlier)]
    # this adapt's own run, by the link it printed: the other workers' tests adapt from the
    # same run in the same store meanwhile
    (mine,) = set(re.findall(r"runs/([0-9a-f]{32})", printed))
    assert list(this.loc[this["run_id"] == mine, "status"]) == ["FINISHED"]

    out = tmp_path / "pred.csv"
    assert infer_main([str(tmp_path / "bundle"), str(recording), "--out", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["predictions"] > 1000 and 0 <= summary["accuracy"] <= 1
    assert {"onset_latency_ms", "missed_onsets", "false_activations_per_min"} <= set(summary)
    assert out.is_file()

    # the registered bundle (the MLflow model adapt logged) exports as the folder predicts
    bundle_uri = next(w for w in printed.split() if w.startswith("models:/chatemg-bundle"))
    exported = tmp_path / "p01.json"
    export = [bundle_uri, "--format", "json", "--out", str(exported),
              "--tracking-uri", f"sqlite:///{folder}/m.db"]  # fmt: skip
    assert export_main(export) == 0, capsys.readouterr().err
    spec, bundle = json.loads(exported.read_text()), Bundle.load(tmp_path / "bundle")
    assert spec["preprocessing"] == meta["preprocessing"] and (tmp_path / "p01.h").is_file()
    envelope = read_dataset("chatemg_csv", recording)[0].envelope
    windows = np.stack([envelope[s : s + 64] for s in range(0, len(envelope) - 64, 50)])
    np.testing.assert_array_equal(lda_predict(spec, windows), bundle.predict(windows))


def test_infer_prints_what_a_patient_feels(bundle, csv_root, tmp_path, capsys):
    """The replay's onset latency, misses and false activations, in JSON and in the text line,
    equal the metrics of its own prediction table."""
    bundle, _, _ = bundle
    bundle.save(tmp_path / "b")
    recording, out = csv_root / "P01" / "rec1.csv", tmp_path / "pred.csv"
    args = [str(tmp_path / "b"), str(recording), "--every", "4", "--out", str(out)]
    assert infer_main([*args, "--json"]) == 0, capsys.readouterr().err
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    table = pd.read_csv(out)
    labels = protocol_labels()
    expected = patient_metrics(labels, table["step"], table["state"])
    # 6 changes to open or close (3 motions), every one reached or missed
    assert len(expected.latencies_ms) + expected.missed_onsets == 6
    assert summary["missed_onsets"] == expected.missed_onsets
    assert summary["onset_latency_ms"] == pytest.approx(expected.onset_latency_ms)
    assert summary["false_activations_per_min"] == pytest.approx(expected.false_activations_per_min)
    assert 0 < summary["onset_latency_ms"] < 1000  # the cue-aligned envelope moves at once
    # and what the decisions did (LibEMG's and ReactEMG's errors), from the same table
    decided = patient_metrics(
        labels, table["step"], table["state"], decisions=table["decision"]
    ).summary()
    for key in ("onsets", "completion_rate", "active_error", "instability", "transition_accuracy"):
        assert summary[key] == pytest.approx(decided[key])
    assert summary["rejection_rate"] is None and summary["controller"] == {
        "reject_below": None,
        "vote": 1,
    }
    assert summary["causal"] is True
    assert infer_main(args) == 0
    line = capsys.readouterr().out
    assert f"onset latency {expected.onset_latency_ms:.0f} ms" in line
    assert f"({expected.missed_onsets} missed), false activations" in line
    assert f"transition accuracy {decided['transition_accuracy']:.2f}" in line


def test_infer_flags_override_the_bundles_controller(bundle, csv_root, tmp_path, capsys):
    bundle, _, _ = bundle
    folder = bundle.save(tmp_path / "b")
    recording, out = csv_root / "P01" / "rec1.csv", tmp_path / "pred.csv"
    args = [str(folder), str(recording), "--every", "4", "--out", str(out), "--json"]
    assert infer_main([*args, "--reject-below", "0.999", "--vote", "3"]) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["controller"] == {"reject_below": 0.999, "vote": 3}
    table = pd.read_csv(out)
    assert summary["rejection_rate"] == pytest.approx((table["decision"] == -1).mean())
    assert infer_main([*args, "--reject-below", "0"]) == 0  # 0: reject nothing
    assert json.loads(capsys.readouterr().out.strip())["controller"]["reject_below"] is None
    assert infer_main([*args, "--vote", "0"]) == 2
    err = capsys.readouterr().err.strip()
    assert (
        err == "chatemg-infer: error: --reject-below / --vote: vote must be >= 1 predictions, got 0"
    )


def test_adapt_window_flags_win_over_the_runs_lengths(trained_run, csv_root, tmp_path, capsys):
    folder, run_id = trained_run
    args = [str(csv_root / "P01" / "rec1.csv"), "--run-id", run_id, "--n-synthetic", "2",
            "--tracking-uri", f"sqlite:///{folder}/m.db", "--out", str(tmp_path / "b"),
            "--window-length", "48", "--prompt-length", "20"]  # fmt: skip
    assert adapt_main(args) == 0, capsys.readouterr().err
    meta = json.loads((tmp_path / "b" / "bundle.json").read_text())
    assert meta["window_length"] == 48 and meta["summary"]["prompt_length"] == 20


@pytest.mark.parametrize(
    ("flags", "message"),
    [
        (["--window-length", "256"], "window length 256 (--window-length) is longer than the"),
        (["--prompt-length", "64"], "prompt length 64 (--prompt-length) must be at least 1"),
    ],
    ids=["window-past-the-context", "prompt-not-shorter-than-the-window"],
)
def test_adapt_lengths_the_generators_cannot_take_are_one_line(
    trained_run, tmp_path, capsys, flags, message
):
    folder, run_id = trained_run
    uri = f"sqlite:///{folder}/m.db"
    args = ["missing.csv", "--run-id", run_id, "--tracking-uri", uri, "--out", str(tmp_path / "b")]
    code = adapt_main([*args, *flags])
    assert code == 2
    (error,) = capsys.readouterr().err.strip().splitlines()
    assert error.startswith("chatemg-adapt: error:") and message in error, error
    assert not (tmp_path / "b").exists()


def test_adapt_bad_input_is_one_line(trained_run, tmp_path, capsys):
    folder, run_id = trained_run
    code = adapt_main([str(tmp_path / "missing.csv"), "--run-id", run_id, "--tracking-uri",
                       f"sqlite:///{folder}/m.db", "--out", str(tmp_path / "b")])  # fmt: skip
    assert code == 2
    error = capsys.readouterr().err.strip()
    assert error.startswith("chatemg-adapt: error:") and "missing.csv" in error
    assert not (tmp_path / "b").exists()
