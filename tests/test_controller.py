"""The controller between classifier and hand: rejection holds, the vote outlasts a flicker, a
bundle carries both, and their cost in latency and gain in stability show in the metrics."""

import json
from dataclasses import replace

import numpy as np
import pytest

from chatemg.intents import Intent
from chatemg.session.bundle import Bundle, BundleError
from chatemg.session.controller import DIRECT, REJECTED, Controller, orthosis_state
from chatemg.session.patient_metrics import orthosis_states, patient_metrics
from chatemg.session.stream import replay

from builders import protocol_lda_bundle

R, OP, C, X = int(Intent.RELAX), int(Intent.OPEN), int(Intent.CLOSE), REJECTED


def sure(*intents: int, confidence: float = 1.0) -> np.ndarray:
    """Probabilities that put ``confidence`` on each intent in turn."""
    rows = np.full((len(intents), 3), (1 - confidence) / 2)
    rows[np.arange(len(intents)), intents] = confidence
    return rows


def test_a_hesitant_prediction_is_rejected_and_holds_the_hand():
    probabilities = np.array([[0.1, 0.8, 0.1], [0.3, 0.35, 0.35], [0.1, 0.1, 0.8]])
    decisions = Controller(reject_below=0.6).decide(probabilities)
    assert decisions.tolist() == [OP, X, C]
    assert orthosis_states(decisions).tolist() == [OP, OP, C]
    assert orthosis_state(C, X) == C and orthosis_state(OP, R) == OP
    assert DIRECT.decide(probabilities).tolist() == [OP, OP, C]  # argmax: the first of a tie


def test_the_vote_outlasts_a_flicker_and_a_tie_goes_to_the_latest():
    intents = [R, R, OP, R, OP, OP, C, C, C]
    assert Controller(vote=3).decide(sure(*intents)).tolist() == [R, R, R, R, OP, OP, OP, C, C]
    assert Controller(vote=2).decide(sure(R, OP)).tolist() == [R, OP]
    # a rejection is a vote: two hesitant opens after a sure one hold the hand
    probabilities = np.vstack([sure(OP), sure(OP, confidence=0.4), sure(OP, confidence=0.4)])
    decisions = Controller(reject_below=0.5, vote=3).decide(probabilities)
    assert decisions.tolist() == [OP, X, X] and orthosis_states(decisions).tolist() == [OP] * 3


@pytest.mark.parametrize(
    "controller", [DIRECT, Controller(0.6), Controller(vote=4), Controller(0.5, 7)], ids=str
)
def test_a_whole_stream_is_decided_as_one_prediction_at_a_time(controller):
    rng = np.random.default_rng(0)
    # runs of one intent with flickers and near-ties, as a stream's probabilities come
    probabilities = rng.dirichlet([1.0, 1.0, 1.0], size=400)
    probabilities[::7] = [0.4, 0.4, 0.2]  # ties: the first wins
    decider = controller.start()
    one_by_one = [decider.push(row)[2] for row in probabilities]
    assert controller.decide(probabilities).tolist() == one_by_one
    assert controller.decide(probabilities[:3]).tolist() == one_by_one[:3]  # shorter than a vote
    assert controller.decide(np.zeros((0, 3))).tolist() == []


@pytest.mark.parametrize(
    "options", [{"reject_below": 0}, {"reject_below": 1.5}, {"vote": 0}], ids=str
)
def test_options_outside_their_range_are_refused(options):
    with pytest.raises(ValueError, match=r"reject_below|vote"):
        Controller(**options)


def test_options_are_read_back_and_default_to_passing_every_prediction_on():
    assert Controller.from_params(None) == Controller.from_params({}) == DIRECT
    assert not DIRECT.rejects and DIRECT.vote == 1
    chosen = Controller(0.7, 5)
    assert Controller.from_params(json.loads(json.dumps(chosen.params()))) == chosen


@pytest.fixture
def bundle():
    return protocol_lda_bundle()


def test_a_bundle_carries_its_controller(bundle, tmp_path):
    bundle, _, _ = bundle
    folder = replace(bundle, controller=Controller(0.6, 3)).save(tmp_path / "b")
    meta = json.loads((folder / "bundle.json").read_text())
    assert meta["controller"] == {"reject_below": 0.6, "vote": 3}
    assert Bundle.load(folder).controller == Controller(0.6, 3)
    del meta["controller"]  # a bundle written before the controller: passes every intent on
    (folder / "bundle.json").write_text(json.dumps(meta))
    assert Bundle.load(folder).controller == DIRECT
    meta["controller"] = {"vote": -2}
    (folder / "bundle.json").write_text(json.dumps(meta))
    with pytest.raises(BundleError, match="bad controller"):
        Bundle.load(folder)


def test_the_stream_decides_as_the_controller_does_on_the_whole_replay(bundle):
    bundle, envelope, labels = bundle
    controlled = replace(bundle, controller=Controller(0.9, 5))
    rows = replay(controlled, envelope, labels, every=3).predictions
    windows = np.stack([envelope[s - 63 : s + 1] for s in rows["step"]])
    probabilities = bundle.predict_proba(windows)
    np.testing.assert_array_equal(rows["intent"], bundle.predict(windows))
    np.testing.assert_allclose(rows["confidence"], probabilities.max(axis=1))
    np.testing.assert_array_equal(rows["decision"], Controller(0.9, 5).decide(probabilities))
    np.testing.assert_array_equal(rows["state"], orthosis_states(rows["decision"]))


def test_the_vote_trades_latency_for_stability_as_the_metrics_measure(bundle):
    """A noisy recording replayed every step: a 9-prediction vote flickers less and answers
    later than each prediction on its own."""
    bundle, envelope, labels = bundle
    noisy = np.clip(envelope + np.random.default_rng(5).normal(0, 120, envelope.shape), 0, 999)
    felt = {}
    for vote in (1, 9):
        rows = replay(replace(bundle, controller=Controller(vote=vote)), noisy, labels).predictions
        felt[vote] = patient_metrics(
            labels, rows["step"], rows["state"], decisions=rows["decision"]
        ).summary()
    assert felt[9]["instability"] < felt[1]["instability"]
    assert felt[9]["onset_latency_ms"] > felt[1]["onset_latency_ms"]
    assert felt[9]["false_activations_per_min"] <= felt[1]["false_activations_per_min"]
