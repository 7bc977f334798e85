"""What a patient feels on hand-made streams whose answers are worked out here: onset latency,
false activations, completion, and the decisions' active error, instability, rejection rate
and transition accuracy."""

import math

import numpy as np
import pytest

from chatemg.intents import Intent
from chatemg.session.controller import REJECTED
from chatemg.session.patient_metrics import (
    NAN_SUMMARY,
    PatientMetrics,
    orthosis_states,
    patient_metrics,
)
from chatemg.session.stream import orthosis_state

R, OP, C, N = int(Intent.RELAX), int(Intent.OPEN), int(Intent.CLOSE), int(Intent.NONE)
X = REJECTED


def runs(*pieces):
    return np.concatenate([[label] * n for label, n in pieces]).astype(np.int64)


def test_a_clean_motion_every_step():
    # relax 0-9, open 10-19, relax 20-29, close 30-39; the hand opens at 13 and closes at 33
    labels = runs((R, 10), (OP, 10), (R, 10), (C, 10))
    states = runs((R, 13), (OP, 20), (C, 7))
    m = patient_metrics(labels, np.arange(40), states)
    assert m.latencies_ms == (30.0, 30.0)  # 3 steps at 100 Hz, for open and for close
    assert m.onset_latency_ms == 30.0 and m.missed_onsets == 0
    # steady: relax 10 + open 13..19 (7) + relax 10 + close 33..39 (7) = 34 steps
    assert m.steady_steps == 34 and m.false_activations == 0
    assert m.false_activations_per_min == 0.0


def test_a_false_activation_in_relax_and_a_missed_close():
    labels = runs((R, 20), (OP, 20), (R, 20), (C, 20))  # T = 80
    steps = np.arange(3, 80, 4)  # 3, 7, ..., 79: 20 predictions
    intents = [R, R, C, R, R, OP, OP, R, OP, R, R, C, OP, R, R, R, OP, R, OP, R]
    states = orthosis_states(np.array(intents))
    m = patient_metrics(labels, steps, states)
    # open reached at 23 (3 steps after the change at 20); close never reached: a miss
    assert m.latencies_ms == (30.0,) and m.missed_onsets == 1
    # false: the close at 11 in the first relax (expected relax), the close at 47 in the relax
    # after open (expected open); the switch back to open at 51 is not one
    assert m.false_activations == 2
    # steady: first relax 3..19 (17, from the first prediction) + open 23..39 (17) + relax 20
    assert m.steady_steps == 54
    assert m.false_activations_per_min == pytest.approx(2 / (54 / 100 / 60))
    assert m.onsets == 2 and m.summary()["completion_rate"] == 0.5


def test_a_change_to_relax_is_no_onset_and_an_intent_already_held_is_reached_at_once():
    labels = runs((OP, 5), (R, 5), (OP, 5))
    m = patient_metrics(labels, np.arange(15), np.full(15, OP))
    assert m.latencies_ms == (0.0,)  # one onset (the second open), reached at its first step
    assert m.missed_onsets == 0 and m.steady_steps == 15 and m.false_activations == 0


def test_none_labels_are_no_steady_time_and_the_median_is_over_reached_onsets():
    # close 0-3, none 4-5, open 6-9 (reached at 8: 20 ms), relax 10-11, close 12-15 (at 15: 30)
    labels = runs((C, 4), (N, 2), (OP, 4), (R, 2), (C, 4))
    states = runs((C, 8), (OP, 7), (C, 1))
    m = patient_metrics(labels, np.arange(16), states)
    assert m.latencies_ms == (20.0, 30.0) and m.onset_latency_ms == 25.0
    assert m.steady_steps == 4 + 2 + 2 + 1  # close, open 8-9, relax, close 15
    # the first switch (relax -> close at step 0) goes to the first run's expected close
    assert m.false_activations == 0


def test_a_switch_after_reaching_an_intent_is_false_and_sample_rate_scales_the_times():
    labels = runs((R, 4), (OP, 8))
    states = runs((R, 5), (OP, 3), (C, 4))  # opens at 5, closes at 8 inside the open run
    m = patient_metrics(labels, np.arange(12), states, sample_rate=50)
    assert m.latencies_ms == (20.0,)  # 1 step at 50 Hz
    assert m.false_activations == 1 and m.steady_steps == 4 + 7
    assert m.false_activations_per_min == pytest.approx(1 / (11 / 50 / 60))


def test_nothing_measured_is_nan_and_streams_pool():
    empty = patient_metrics(runs((R, 5)), np.zeros(0, dtype=np.int64), np.zeros(0))
    assert math.isnan(empty.onset_latency_ms) and math.isnan(empty.false_activations_per_min)
    a = PatientMetrics((10.0,), 1, 1, 600)
    b = PatientMetrics((30.0, 40.0), 0, 2, 5400)
    pooled = PatientMetrics.pool([a, b])
    assert pooled.onset_latency_ms == 30.0 and pooled.missed_onsets == 1
    assert pooled.false_activations_per_min == pytest.approx(3.0)  # 3 over 60 s at 100 Hz
    nan = float("nan")
    assert pooled.summary() == pytest.approx(
        {
            "onset_latency_ms": 30.0,
            "missed_onsets": 1,
            "false_activations_per_min": pytest.approx(3.0),
            "onsets": 4,
            "completion_rate": 0.75,
            "active_error": nan,
            "instability": nan,
            "transition_accuracy": nan,
            "rejection_rate": nan,
        },
        nan_ok=True,
    )
    assert set(NAN_SUMMARY) == set(pooled.summary())


def test_orthosis_states_follow_the_rule():
    intents = np.array([R, OP, R, C, R, R, OP])
    expected, state = [], Intent.RELAX
    for i in intents:
        state = orthosis_state(state, Intent(int(i)))
        expected.append(int(state))
    assert orthosis_states(intents).tolist() == expected == [R, OP, OP, C, C, C, OP]


@pytest.mark.parametrize(
    "steps, states",
    [(np.array([0, 0]), np.array([R, R])), (np.array([5]), np.array([R])), (np.arange(2), [R])],
)
def test_bad_streams_are_refused(steps, states):
    with pytest.raises(ValueError):
        patient_metrics(np.zeros(5, dtype=np.int64), steps, np.asarray(states))


def test_active_error_counts_wrong_moves_and_instability_the_excess_changes():
    # one prediction every 2 steps over relax, open, relax, close (5 predictions each)
    labels = runs((R, 10), (OP, 10), (R, 10), (C, 10))
    decisions = np.array([R, OP, R, R, R, R, OP, OP, C, OP, R, R, R, R, R, R, C, C, C, C])
    m = patient_metrics(
        labels, np.arange(0, 40, 2), orthosis_states(decisions), decisions=decisions
    )
    # 9 decisions of open or close: the open in the first relax and the close in open are wrong
    assert (m.active_decisions, m.active_wrong) == (9, 2)
    assert m.summary()["active_error"] == pytest.approx(2 / 9)
    # 7 decision changes against 3 label changes over 20 predictions
    assert (m.decision_changes, m.label_changes, m.scored_decisions) == (7, 3, 20)
    assert m.summary()["instability"] == pytest.approx(4 / 20)
    assert math.isnan(m.summary()["rejection_rate"])  # the controller rejects nothing
    steady = patient_metrics(labels, np.arange(0, 40, 2), orthosis_states(decisions))
    assert math.isnan(steady.summary()["active_error"])  # no decisions given: not measured
    assert steady.latencies_ms == m.latencies_ms and steady.false_activations == 2


def test_rejections_are_counted_apart_and_left_out_of_the_other_errors():
    labels = runs((R, 4), (OP, 4))
    decisions = np.array([R, R, X, R, X, OP, OP, OP])
    states = orthosis_states(decisions)
    assert states.tolist() == [R, R, R, R, R, OP, OP, OP]  # a rejection holds the hand
    m = patient_metrics(labels, np.arange(8), states, decisions=decisions, rejecting=True)
    summary = m.summary()
    assert summary["rejection_rate"] == 2 / 8 and m.predictions == 8
    assert m.scored_decisions == 6 and summary["instability"] == 0.0  # R R R OP OP OP
    assert summary["active_error"] == 0.0 and summary["transition_accuracy"] == 1.0
    noted = patient_metrics(labels, np.arange(8), states, decisions=np.full(8, R), rejecting=True)
    assert noted.summary()["rejection_rate"] == 0.0  # rejection on, nothing rejected
    with pytest.raises(ValueError, match="decisions"):
        patient_metrics(labels, np.arange(8), states, decisions=decisions[:3])


def test_transition_accuracy_wants_the_switch_in_the_buffer_and_no_flicker_after():
    # at 10 Hz the buffer is 5 steps either side of a change
    labels = runs((R, 20), (OP, 20), (R, 20), (C, 20), (N, 5))
    decisions = runs((R, 22), (OP, 21), (R, 7), (C, 1), (R, 11), (C, 18), (R, 5))
    m = patient_metrics(
        labels, np.arange(85), orthosis_states(decisions), sample_rate=10, decisions=decisions
    )
    # relax -> open at 20: switched at 22, open to its end: correct
    # open -> relax at 40: switched at 43, but a close at 50 in the relax after: wrong
    # relax -> close at 60: switched at 62, close to its end: correct; the change to none: none
    assert (m.transitions, m.transitions_correct) == (3, 2)
    assert m.summary()["transition_accuracy"] == pytest.approx(2 / 3)
    late = runs((R, 26), (OP, 59))  # switches at 26, after the first buffer's end at 25
    m = patient_metrics(
        labels, np.arange(85), orthosis_states(late), sample_rate=10, decisions=late
    )
    assert m.transitions_correct == 0


def test_pooled_rejections_stay_unmeasured_unless_a_part_measured_them():
    off, on = PatientMetrics(predictions=10), PatientMetrics(predictions=30, rejected=3)
    assert PatientMetrics.pool([off, off]).rejected is None
    assert PatientMetrics.pool([on, on]).summary()["rejection_rate"] == pytest.approx(0.1)
