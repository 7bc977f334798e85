"""The benchmark's per-recording onset latency, false activations and the decisions' errors:
continuous recordings only, computed as chatemg-infer's default (causal) replay would."""

import math
from dataclasses import replace

import numpy as np
import pytest

from chatemg.bench.app import cell_spec
from chatemg.bench.cell import (
    FELT,
    RESULT_COLUMNS,
    continuous,
    felt,
    run_cell,
    scored_recordings,
)
from chatemg.bench.methods import SelfMethod
from chatemg.bench.spec import CellSpec, QueryMode
from chatemg.classifiers.linear import LDAClassifier
from chatemg.data.causal import streamed_envelope
from chatemg.data.myoarmband import read_myoarmband
from chatemg.data.simulated import SimulatorConfig, simulate
from chatemg.errors import ConfigError
from chatemg.protocol.dataset_scenarios import scenario_for
from chatemg.protocol.scenarios import make_folds
from chatemg.protocol.splits import split_support_query
from chatemg.protocol.windows import WindowSpec
from chatemg.session.bundle import Bundle
from chatemg.session.controller import Controller
from chatemg.session.patient_metrics import patient_metrics
from chatemg.session.stream import replay

from builders import composed

WINDOW = WindowSpec(64, 8)


@pytest.fixture(scope="module")
def recordings():
    return simulate(SimulatorConfig(n_subjects=2, recordings_per_condition=2))


def test_the_cell_replays_the_query_as_chatemg_infer_does(recordings):
    recording = recordings[recordings.ids[0]]
    assert continuous(recording)
    split = split_support_query(recording, WINDOW)
    classifier = LDAClassifier().fit(split.support.x, split.support.y)
    start, stop = recording.motions[1][0], recording.motions[-1][1]
    got = felt(classifier, ((recording, (start, stop)),), 64, 4)
    # the stretch as a live loop streamed it: the recording's causal envelope
    streamed = replay(
        Bundle(classifier, "lda", 64, {}), streamed_envelope(recording)[start:stop],
        recording.labels[start:stop], every=4,
    ).predictions  # fmt: skip
    expected = patient_metrics(
        recording.labels[start:stop], streamed["step"], streamed["state"],
        decisions=streamed["decision"],
    ).summary()  # fmt: skip
    assert got == pytest.approx(expected, nan_ok=True)
    assert math.isfinite(got["onset_latency_ms"]) and got["missed_onsets"] >= 0
    for rate in ("completion_rate", "active_error", "instability", "transition_accuracy"):
        assert 0 <= got[rate] <= 1
    assert got["onsets"] > 0 and math.isnan(got["rejection_rate"])  # rejection is off


@pytest.mark.parametrize("query", [QueryMode.SAME_RECORDING, QueryMode.LATER_RECORDINGS])
def test_simulated_recordings_have_what_a_patient_feels(recordings, query):
    folds = make_folds(recordings, scenario_for("simulated", "condition"))
    spec = CellSpec(SelfMethod, WINDOW, prompt_length=38, query=query)
    table = run_cell(recordings, folds, spec, LDAClassifier).recordings
    assert tuple(table.columns) == RESULT_COLUMNS and set(FELT) <= set(RESULT_COLUMNS)
    assert np.isfinite(table["onset_latency_ms"]).all()
    assert (table["onset_latency_ms"] >= 0).all() and (table["missed_onsets"] >= 0).all()
    assert (table["false_activations_per_min"] >= 0).all()


def test_the_replay_step_is_a_setting(recordings):
    folds = make_folds(recordings, scenario_for("simulated", "condition"))
    spec = CellSpec(SelfMethod, WINDOW, prompt_length=38)
    (first, *_) = scored_recordings(recordings, folds, spec)
    (stream,) = first.streams
    assert stream[1] == (first.recording.motions[1][0], first.recording.motions[-1][1])
    classifier = LDAClassifier().fit(first.split.support.x, first.split.support.y)
    for every in (1, 4):
        assert math.isfinite(felt(classifier, first.streams, 64, every)["onset_latency_ms"])
    with pytest.raises(ConfigError, match="stream_every must be >= 1"):
        replace(spec, stream_every=0)


def test_recordings_stitched_from_files_have_none(myoarmband_root):
    for stitch in (True, False):
        recordings = read_myoarmband(myoarmband_root, stitch=stitch)
        recording = recordings[recordings.ids[0]]
        assert not continuous(recording)
        folds = make_folds(recordings, scenario_for("myoarmband", "condition"))
        spec = CellSpec(SelfMethod, WINDOW, prompt_length=38)
        scored = list(scored_recordings(recordings, folds, spec))
        assert scored and all(item.streams == () for item in scored)
    got = felt(LDAClassifier(), (), 64, 4)
    assert all(math.isnan(got[k]) for k in FELT)


def test_the_cells_controller_is_a_setting_and_its_rejections_are_counted(recordings):
    spec = cell_spec(composed("controller.reject_below=0.9", "controller.vote=3"), SelfMethod)
    assert spec.controller == Controller(0.9, 3)
    assert cell_spec(composed(), SelfMethod).controller == Controller()
    folds = make_folds(recordings, scenario_for("simulated", "condition"))
    (first, *_) = scored_recordings(
        recordings, folds, replace(spec, window=WINDOW, prompt_length=38)
    )
    classifier = LDAClassifier().fit(first.split.support.x, first.split.support.y)
    direct = felt(classifier, first.streams, 64, 4)
    voted = felt(classifier, first.streams, 64, 4, spec.controller)
    assert 0 < voted["rejection_rate"] < 1 and math.isnan(direct["rejection_rate"])
    assert voted["instability"] <= direct["instability"]
    with pytest.raises(ConfigError, match="controller: vote must be >= 1"):
        cell_spec(composed("controller.vote=0"), SelfMethod)
