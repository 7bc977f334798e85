"""The causal stream: step by step equals the vectorised recipe, and no output sees the future."""

import json

import numpy as np
import pandas as pd
import pytest

from chatemg.classifiers.linear import LDAClassifier
from chatemg.cli.infer import main as infer_main
from chatemg.data.causal import (
    CausalMedianFilter,
    CausalMyoEnvelope,
    StreamRecipe,
    streamed_envelope,
)
from chatemg.data.datasets import read_dataset
from chatemg.data.envelope import MedianFilter, MyoEnvelope
from chatemg.data.simulated import SimulatorConfig, simulate
from chatemg.session.bundle import Bundle
from chatemg.session.stream import replay

from builders import envelope_for, protocol_labels, raw_myo, write_authors_csv


def _pushed(recipe: StreamRecipe, samples: np.ndarray) -> np.ndarray:
    stream = recipe.stream()
    return np.stack([out for sample in samples for out in stream.push(sample)])


def test_the_stream_step_by_step_equals_the_vectorised_recipe():
    envelope = envelope_for(protocol_labels(motions=1))
    recipe = StreamRecipe()
    np.testing.assert_array_equal(_pushed(recipe, envelope), recipe.apply(envelope))
    raw = np.concatenate([raw_myo(301, i, seed=int(i)) for i in (0, 1, 2)]) + 7
    recipe = StreamRecipe("raw", 9, MyoEnvelope().params())
    np.testing.assert_array_equal(_pushed(recipe, raw), recipe.apply(raw))
    assert len(recipe.apply(raw)) == len(MyoEnvelope()(raw))


def test_a_prefix_gives_the_same_output_but_the_offline_recipe_looks_ahead():
    raw = np.concatenate([raw_myo(400, i, seed=int(i)) for i in (1, 0, 2)]) + 5
    half = len(raw) // 2
    for causal in (CausalMyoEnvelope(), CausalMedianFilter()):
        x = raw if isinstance(causal, MyoEnvelope) else np.abs(raw) * 10
        np.testing.assert_array_equal(causal(x[:half])[: half // 2], causal(x)[: half // 2])
    offline = MyoEnvelope()
    assert not np.array_equal(offline(raw[:half]), offline(raw)[: len(offline(raw[:half]))])


def test_the_causal_median_is_the_centred_one_delayed_by_half_its_kernel():
    rng = np.random.default_rng(1)
    x = rng.integers(0, 999, size=(200, 8))
    causal, centred = CausalMedianFilter(9), MedianFilter(9)
    assert causal.delay_samples == 4 and causal.delay_ms == 40.0
    np.testing.assert_array_equal(causal(x)[8:], centred(x)[4:-4])


def test_the_running_dc_is_the_cumulative_mean():
    raw = raw_myo(500, 1, seed=3) + 20
    dc = CausalMyoEnvelope().dc(raw.astype(float))
    np.testing.assert_allclose(dc[-1], raw.mean(axis=0))
    np.testing.assert_allclose(dc[9], raw[:10].mean(axis=0))


@pytest.fixture
def causal_bundle(tmp_path):
    """An LDA bundle trained on causal envelopes of a synthetic recording, saved."""
    labels = protocol_labels()
    envelope = StreamRecipe().apply(envelope_for(labels, seed=1))
    starts = np.random.default_rng(0).integers(0, len(labels) - 64, 300)
    x = np.stack([envelope[s : s + 64] for s in starts])
    classifier = LDAClassifier().fit(x, labels[starts + 63])
    preprocessing = {"stream": StreamRecipe().params()}
    return Bundle(classifier, "lda", 64, preprocessing).save(tmp_path / "bundle")


def _infer(bundle, csv, out, *extra) -> pd.DataFrame:
    assert infer_main([str(bundle), str(csv), "--out", str(out), "--json", *extra]) == 0
    return pd.read_csv(out)


def test_causality_black_box_a_recording_and_its_first_half(causal_bundle, tmp_path, capsys):
    """chatemg-infer --causal on a recording and on its first half: identical predictions on
    the common samples (the offline path's last 4 samples of the half see no future); two
    motions, 42 s: every sample is a prediction, so the test's time is the recording's length."""
    labels = protocol_labels(motions=2)
    emg = envelope_for(labels, seed=2)
    half = len(labels) // 2
    full = write_authors_csv(tmp_path / "full" / "rec.csv", labels, emg)
    first = write_authors_csv(tmp_path / "half" / "rec.csv", labels[:half], emg[:half])
    whole = _infer(causal_bundle, full, tmp_path / "full.csv", "--causal")
    part = _infer(causal_bundle, first, tmp_path / "half.csv", "--causal")
    summary = json.loads(capsys.readouterr().out.splitlines()[-1])
    assert summary["causal"] is True
    common = whole[whole["step"] <= part["step"].max()]
    assert len(common) == len(part) > 0
    columns = ["step", "intent", "state", "label"]
    pd.testing.assert_frame_equal(common[columns].reset_index(drop=True), part[columns])
    # the stream replays the bundle's recipe: equal to a replay of the causal envelope
    bundle = Bundle.load(causal_bundle)
    direct = replay(bundle, StreamRecipe().apply(emg), labels)
    np.testing.assert_array_equal(whole["intent"], direct.predictions["intent"])


def test_the_default_chatemg_infer_predicts_a_recording_as_its_first_half(
    causal_bundle, tmp_path, capsys
):
    """The acceptance check of issue 50: no flag, a recording and its first half, identical
    predictions (intent, decision, state, confidence) on their common samples."""
    labels = protocol_labels(motions=2)
    emg = envelope_for(labels, seed=4)
    half = len(labels) // 2
    full = write_authors_csv(tmp_path / "full" / "rec.csv", labels, emg)
    first = write_authors_csv(tmp_path / "half" / "rec.csv", labels[:half], emg[:half])
    whole = _infer(causal_bundle, full, tmp_path / "full.csv")
    assert json.loads(capsys.readouterr().out.splitlines()[-1])["causal"] is True
    part = _infer(causal_bundle, first, tmp_path / "half.csv")
    common = whole[whole["step"] <= part["step"].max()].reset_index(drop=True)
    assert len(common) == len(part) == half - 63
    columns = ["step", "intent", "confidence", "decision", "state", "label"]
    pd.testing.assert_frame_equal(common[columns], part[columns])


def test_the_offline_replay_is_a_flag_that_looks_ahead(causal_bundle, tmp_path, capsys):
    """--offline-lookahead replays the reader's centred envelope: the JSON says it is not
    causal, and its predictions are the stream's a bundle would make from the future."""
    labels = protocol_labels(motions=1)
    emg = envelope_for(labels, seed=5)
    csv = write_authors_csv(tmp_path / "rec" / "rec.csv", labels, emg)
    offline = _infer(causal_bundle, csv, tmp_path / "offline.csv", "--offline-lookahead")
    assert json.loads(capsys.readouterr().out.splitlines()[-1])["causal"] is False
    bundle = Bundle.load(causal_bundle)
    centred = replay(bundle, read_dataset("chatemg_csv", csv)[0].envelope, labels)
    np.testing.assert_array_equal(offline["intent"], centred.predictions["intent"])
    causal = _infer(causal_bundle, csv, tmp_path / "causal.csv")
    assert (causal["intent"] != offline["intent"]).any()  # 40 ms later at the edges
    with pytest.raises(SystemExit) as exited:  # argparse's own exit for a usage error
        infer_main([str(causal_bundle), str(csv), "--offline-lookahead", "--causal"])
    assert exited.value.code == 2 and "not allowed with argument" in capsys.readouterr().err


@pytest.mark.realdata
def test_causality_on_a_held_out_public_recording(shared_data, causal_bundle, tmp_path):
    """The black-box check on a Myo Armband recording (causal DC, unfiltered), as a CSV: its
    first 30 s (every sample is a prediction) and their first half."""
    options = {"envelope": CausalMyoEnvelope(), "filtering": MedianFilter(1)}
    recordings = read_dataset("myoarmband", shared_data / "myoarmband", **options)
    recording = recordings[recordings.ids[-1]]
    labels, envelope = recording.labels[:3000], recording.envelope[:3000]
    half = len(labels) // 2
    full = write_authors_csv(tmp_path / "f" / "r.csv", labels, envelope)
    first = write_authors_csv(tmp_path / "h" / "r.csv", labels[:half], envelope[:half])
    whole = _infer(causal_bundle, full, tmp_path / "full.csv", "--causal")
    part = _infer(causal_bundle, first, tmp_path / "half.csv", "--causal")
    common = whole[whole["step"] <= part["step"].max()].reset_index(drop=True)
    pd.testing.assert_frame_equal(common[["step", "intent"]], part[["step", "intent"]])


def test_causal_reader_options_build_the_causal_envelope():
    offline = read_dataset("simulated", n_subjects=1, recordings_per_condition=1)
    causal = read_dataset("simulated", causal=True, n_subjects=1, recordings_per_condition=1)
    a, b = offline[0], causal[0]
    assert a.envelope.shape == b.envelope.shape and not np.array_equal(a.envelope, b.envelope)
    unfiltered = read_dataset(
        "simulated", filtering=MedianFilter(1), n_subjects=1, recordings_per_condition=1
    )
    np.testing.assert_array_equal(b.envelope, CausalMedianFilter()(unfiltered[0].envelope))


@pytest.mark.parametrize("kernel", [1, 3, 9])
def test_the_causal_median_follows_from_the_centred_one_alone(kernel):
    rng = np.random.default_rng(kernel)
    causal = CausalMedianFilter(kernel)
    for length in (0, 2, 7, 300):
        x = rng.integers(0, 1200, size=(length, 8))
        np.testing.assert_array_equal(causal.from_centred(MedianFilter(kernel)(x)), causal(x))


def test_a_recordings_stream_comes_from_what_its_reader_recorded(myoarmband_root):
    config = SimulatorConfig(n_subjects=1, recordings_per_condition=1)
    (recording, *_) = simulate(config)
    (unfiltered, *_) = simulate(config, filtering=MedianFilter(1))
    expected = CausalMedianFilter()(unfiltered.envelope)
    np.testing.assert_array_equal(streamed_envelope(recording), expected)
    (causal, *_) = simulate(config, filtering=CausalMedianFilter())
    assert streamed_envelope(causal) is causal.envelope  # causal already
    (zeros, *_) = simulate(config, filtering=MedianFilter(edge="zeros"))
    assert streamed_envelope(zeros) is None  # the zero padding hides the first samples
    offline = read_dataset("myoarmband", myoarmband_root)[0]
    assert streamed_envelope(offline) is None  # the whole file's DC needs the raw samples
    live = read_dataset("myoarmband", myoarmband_root, causal=True)[0]
    assert streamed_envelope(live) is live.envelope
