"""Scenario selection: who trains the generators, who is new, and the checks on every fold."""

from dataclasses import replace

import pytest

from chatemg.data.datasets import read_dataset
from chatemg.errors import ScenarioError
from chatemg.protocol.dataset_scenarios import scenario_for
from chatemg.protocol.scenarios import ScenarioSpec, check_fold, make_folds
from chatemg.protocol.validation import validation_split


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


def test_a_shared_pool_serves_every_subject_fold_without_the_evaluated_subjects(simulated):
    spec = scenario_for("simulated", "subject", held_out_subjects=("S1", "S2"))
    folds = make_folds(simulated, spec)
    assert len(folds) == 2 and folds[0].pool_ids == folds[1].pool_ids
    assert {simulated[i].subject for i in folds[0].pool_ids} == {"S3"}
    per_fold = make_folds(simulated, replace(spec, generator_pool="per_fold"))
    assert {simulated[i].subject for i in per_fold[0].pool_ids} == {"S2", "S3"}
    assert per_fold[0].pool_ids == per_fold[0].train_ids


def test_every_subject_evaluated_leaves_no_shared_pool_so_folds_train_their_own(simulated):
    folds = make_folds(simulated, scenario_for("simulated", "subject"))
    for fold in folds:
        assert fold.pool_ids == fold.train_ids


def test_the_fold_check_refuses_a_shared_pool_holding_an_evaluated_subject(simulated):
    spec = scenario_for("simulated", "subject", held_out_subjects=("S1", "S2"))
    fold = make_folds(simulated, spec)[0]  # S1's fold; S2 is evaluated by the other
    leaky = replace(fold, generator_ids=fold.train_ids)  # S2 and S3: S2 is evaluated
    with pytest.raises(ScenarioError, match="shared generator pool holds evaluated subject 'S2'"):
        check_fold(simulated, spec, leaky, {"S1", "S2"})
    with pytest.raises(ScenarioError, match="generator_pool must be one of"):
        replace(spec, generator_pool="everyone")


def test_recipes_are_chosen_on_a_split_of_the_pool_that_reads_no_inferral_recording():
    recordings = read_dataset("simulated", n_subjects=8, recordings_per_condition=1)
    held_out = {"held_out_subjects": ["S1", "S2", "S3", "S4"]}
    for scenario, fields in (("condition", {}), ("session", {}), ("subject", held_out)):
        folds = make_folds(recordings, scenario_for("simulated", scenario, **fields))
        split = validation_split(recordings, folds, seed=0)
        pool = {i for fold in folds for i in fold.pool_ids}
        infer = {i for fold in folds for i in fold.infer_ids}
        assert set(split.fit.ids) | set(split.validation.ids) == pool
        assert not (set(split.fit.ids) | set(split.validation.ids)) & infer
        fit_subjects = {r.subject for r in split.fit}
        assert set(split.subjects) == {r.subject for r in split.validation}
        assert not fit_subjects & set(split.subjects)
        assert len(split.subjects) == round(0.25 * len(fit_subjects | set(split.subjects)))
    assert validation_split(recordings, folds, seed=1).subjects != split.subjects
    every_subject_evaluated = make_folds(recordings, scenario_for("simulated", "subject"))
    with pytest.raises(ScenarioError, match="a validation split needs two"):
        validation_split(recordings, every_subject_evaluated, seed=0)
