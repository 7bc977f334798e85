"""Scenario selection: who trains the generators, who is new, and the checks on every fold."""

import pytest

from chatemg.data.registry import read_dataset, scenario_for
from chatemg.errors import ScenarioError
from chatemg.protocol.scenarios import ScenarioSpec, make_folds


@pytest.fixture(scope="module")
def simulated():
    return read_dataset("simulated", n_subjects=3, recordings_per_condition=2)


def assert_valid(recordings, fold):
    assert fold.train_ids and fold.infer_ids
    assert not set(fold.train_ids) & set(fold.infer_ids)
    if fold.held_out_subject is not None:
        assert all(recordings[i].subject != fold.held_out_subject for i in fold.train_ids)
        assert all(recordings[i].subject == fold.held_out_subject for i in fold.infer_ids)


def test_condition_trains_on_a_and_infers_on_b(simulated):
    (fold,) = make_folds(simulated, scenario_for("simulated", "condition"))
    assert_valid(simulated, fold)
    assert {simulated[i].condition for i in fold.train_ids} == {"A"}
    assert {simulated[i].condition for i in fold.infer_ids} == {"B"}
    assert len(fold.train_ids) + len(fold.infer_ids) == len(simulated)


def test_session_trains_on_1_and_infers_on_2(simulated):
    (fold,) = make_folds(simulated, scenario_for("simulated", "session"))
    assert_valid(simulated, fold)
    assert {simulated[i].session for i in fold.infer_ids} == {"2"}


def test_subject_folds_leave_each_subject_out(simulated):
    folds = make_folds(simulated, scenario_for("simulated", "subject"))
    assert [f.held_out_subject for f in folds] == ["S1", "S2", "S3"]
    for fold in folds:
        assert_valid(simulated, fold)
        assert len(fold.infer_ids) == 8  # 2 sessions x 2 conditions x 2 recordings
    capped = make_folds(
        simulated,
        scenario_for("simulated", "subject", held_out_subjects=("S2",), max_infer_per_subject=3),
    )
    assert [(f.held_out_subject, len(f.infer_ids)) for f in capped] == [("S2", 3)]


def test_bad_scenarios_are_explained(simulated):
    with pytest.raises(ScenarioError, match="no recording matches the train filter"):
        make_folds(simulated, ScenarioSpec("x", train={"condition": "Z"}))
    with pytest.raises(ScenarioError, match="no metadata column 'arm'"):
        make_folds(simulated, ScenarioSpec("x", infer={"arm": "left"}))
    with pytest.raises(ScenarioError, match="both training and inferral"):
        make_folds(simulated, ScenarioSpec("x", train={"session": "1"}))
    with pytest.raises(ScenarioError, match=r"held-out subject\(s\) \['S9'\]"):
        make_folds(simulated, scenario_for("simulated", "subject", held_out_subjects=("S9",)))
    with pytest.raises(ScenarioError, match="has no 'session' scenario"):
        scenario_for("myoarmband", "session")


@pytest.mark.realdata
def test_public_mapping(shared_data):
    myo = read_dataset("myoarmband", shared_data / "myoarmband")
    (condition,) = make_folds(myo, scenario_for("myoarmband", "condition"))
    assert_valid(myo, condition)
    assert (len(condition.train_ids), len(condition.infer_ids)) == (18, 36)
    subject = make_folds(myo, scenario_for("myoarmband", "subject"))
    assert len(subject) == 18
    for fold in subject:
        assert_valid(myo, fold)
        assert (len(fold.train_ids), len(fold.infer_ids)) == (51, 3)
    ciil = read_dataset("ciil", shared_data / "ciil")
    (session,) = make_folds(ciil, scenario_for("ciil", "session"))
    assert_valid(ciil, session)
    assert (len(session.train_ids), len(session.infer_ids)) == (21, 84)


def test_held_out_subjects_restrict_inferral_outside_loso(simulated):
    spec = scenario_for("simulated", "condition", held_out_subjects=["S2", "S3"])
    (fold,) = make_folds(simulated, spec)
    assert {simulated[i].subject for i in fold.infer_ids} == {"S2", "S3"}
    assert {simulated[i].subject for i in fold.train_ids} == {"S1", "S2", "S3"}
