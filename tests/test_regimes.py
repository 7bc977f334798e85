"""Regimes with headroom: support budgets, later-recording queries, transfer between datasets."""

from dataclasses import replace
from typing import ClassVar

import mlflow
import numpy as np
import pandas as pd
import pytest
from mlflow.tracking import MlflowClient

from chatemg.bench.cell import balanced_accuracy, run_cell
from chatemg.bench.methods import (
    FineTuneMethod,
    OracleMethod,
    SelfMethod,
    SyntheticMethod,
    per_intent_drawn,
)
from chatemg.bench.spec import CellSpec, GeneratorSide, QueryMode
from chatemg.classifiers.linear import LDAClassifier
from chatemg.data.simulated import SimulatorConfig, simulate
from chatemg.errors import ConfigError, ScenarioError, WindowError
from chatemg.generators.augmentation import Jitter
from chatemg.intents import INTENTS
from chatemg.protocol.dataset_scenarios import scenario_for
from chatemg.protocol.scenarios import make_folds
from chatemg.protocol.splits import (
    minimum_support_seconds,
    oracle_split,
    split_support_query,
    support_regions,
)
from chatemg.protocol.windows import Windows, WindowSpec, extract_windows
from chatemg.recording import SAMPLE_RATE_HZ

from builders import bench


@pytest.fixture(scope="module")
def recordings():
    return simulate(SimulatorConfig(n_subjects=2, recordings_per_condition=2))


def test_a_budget_keeps_the_first_seconds_of_each_intent(recordings):
    recording = recordings[recordings.ids[0]]
    regions = support_regions(recording, support_seconds=3.0)
    start, stop = recording.motions[0]
    for intent in INTENTS:
        taken = sum(int((recording.labels[a:b] == intent).sum()) for a, b in regions)
        assert taken == 3 * SAMPLE_RATE_HZ
    assert all(start <= a < b <= stop for a, b in regions)
    for a, b in regions:  # each piece holds one intent
        assert len(set(recording.labels[a:b])) == 1


@pytest.mark.parametrize("seconds", [1.0, 1.3, 2.0])
def test_support_window_counts_follow_the_budget(recordings, seconds):
    recording = recordings[recordings.ids[0]]
    spec = WindowSpec(length=64, stride=8)
    split = split_support_query(recording, spec, support_seconds=seconds)
    budget = round(seconds * SAMPLE_RATE_HZ)
    per_intent = (budget - spec.length) // spec.stride + 1  # one contiguous piece per intent
    assert [int((split.support.y == i).sum()) for i in INTENTS] == [per_intent] * 3


def test_a_budget_shorter_than_a_window_names_the_minimum(recordings):
    recording = recordings[recordings.ids[0]]
    minimum = minimum_support_seconds(recording, 256)
    assert minimum == pytest.approx(2.56)
    with pytest.raises(WindowError, match=r"the minimum is support_seconds=2\.56"):
        split_support_query(recording, WindowSpec(256), support_seconds=1.3)
    split = split_support_query(recording, WindowSpec(256), support_seconds=minimum)
    assert [int((split.support.y == i).sum()) for i in INTENTS] == [1, 1, 1]
    with pytest.raises(ConfigError, match="support_seconds must be > 0"):
        CellSpec(method=SelfMethod, support_seconds=0)


def _cell(recordings, method=SelfMethod, **spec_fields):
    folds = make_folds(recordings, scenario_for("simulated", "condition"))
    spec = CellSpec(method, WindowSpec(64, 8), prompt_length=38, **spec_fields)
    return run_cell(recordings, folds, spec, make_classifier=LDAClassifier)


def test_later_recordings_score_on_the_subjects_next_recordings(recordings):
    same = _cell(recordings).recordings
    later = _cell(recordings, query=QueryMode.LATER_RECORDINGS).recordings
    assert len(same) == 8 and len(later) == 4  # a session's last recording has no later one
    infer = recordings.select(condition="B")
    for row in later.itertuples():
        first, second = infer.select(subject=row.subject, session=row.session).ids
        assert row.recording == first
        following = recordings[second]
        windows = extract_windows(following, following.motions, WindowSpec(64, 8))
        assert row.n_query == len(windows)
    assert np.isfinite(later["accuracy"]).all()
    assert (later["n_query_pure"] > 0).all() and (later["n_query_pure"] < later["n_query"]).all()
    assert later["accuracy_pure"].between(0, 1).all()


def test_pure_accuracy_is_scored_on_the_single_intent_query_windows(recordings):
    scored = _cell(recordings).recordings
    for row in scored.itertuples():
        recording = recordings[row.recording]
        split = split_support_query(recording, WindowSpec(64, 8))
        pure = extract_windows(
            recording, recording.motions[1:], WindowSpec(64, 8, single_intent=True)
        )
        assert row.n_query == len(split.query) and row.n_query_pure == len(pure) > 0
        # Self's LDA is deterministic: train it again and score it on the pure windows alone
        classifier = LDAClassifier().fit(split.support.x, split.support.y)
        assert row.accuracy_pure == np.mean(classifier.predict(pure.x) == pure.y)
        predicted = classifier.predict(split.query.x)
        recalls = [np.mean(predicted[split.query.y == i] == i) for i in np.unique(split.query.y)]
        assert row.balanced_accuracy == pytest.approx(np.mean(recalls))


def test_balanced_accuracy_weighs_every_intent_present_the_same():
    truth = np.array([0] * 8 + [1] * 2)
    never_open = np.zeros(10, dtype=int)  # 80 % accuracy, but open is never recalled
    assert balanced_accuracy(truth, never_open) == 0.5
    assert balanced_accuracy(truth, np.array([0] * 8 + [2, 1])) == 0.75  # 2: no such intent
    assert np.isnan(balanced_accuracy(truth[:0], never_open[:0]))


class GroupSpy(LDAClassifier):
    """LDA that keeps the ``groups`` its ``pretrain`` was given."""

    seen: ClassVar[list] = []

    def _pretrain(self, x, y, groups):
        GroupSpy.seen.append(groups)
        super()._pretrain(x, y, groups)


def test_finetune_pretrains_with_each_window_grouped_by_its_recording(recordings):
    folds = make_folds(recordings, scenario_for("simulated", "condition"))[:1]
    spec = CellSpec(FineTuneMethod, WindowSpec(64, 8), prompt_length=38, pretrain_stride=32)
    GroupSpy.seen = []
    run_cell(recordings, folds, spec, make_classifier=GroupSpy)
    (groups,) = GroupSpy.seen
    pool = WindowSpec(64, 32)
    counts = [
        len(extract_windows(r, r.motions, pool)) for r in recordings.subset(folds[0].pool_ids)
    ]
    assert len(counts) > 1 and np.bincount(groups).tolist() == counts


def test_finetune_pretrains_once_on_the_shared_pool_for_every_fold():
    three = simulate(SimulatorConfig(n_subjects=3, recordings_per_condition=1))
    subjects = sorted({r.subject for r in three})
    spec_shared = scenario_for("simulated", "subject", held_out_subjects=subjects[:2])
    folds = make_folds(three, spec_shared)
    spec = CellSpec(FineTuneMethod, WindowSpec(64, 8), prompt_length=38, pretrain_stride=32)
    GroupSpy.seen = []
    run_cell(three, folds, spec, make_classifier=GroupSpy)
    (groups,) = GroupSpy.seen  # one pre-training serves both folds
    pool = three.subset(folds[0].pool_ids)
    assert {r.subject for r in pool} == {subjects[2]}
    assert len(np.unique(groups)) == len(pool)
    per_fold = make_folds(three, replace(spec_shared, generator_pool="per_fold"))
    GroupSpy.seen = []
    run_cell(three, per_fold, spec, make_classifier=GroupSpy)
    assert len(GroupSpy.seen) == 2  # each fold pre-trains on everyone but its subject


def test_later_recordings_needs_two_recordings_per_session():
    one_each = simulate(SimulatorConfig(n_subjects=2, recordings_per_condition=1))
    with pytest.raises(ScenarioError, match="two or more per session"):
        _cell(one_each, query=QueryMode.LATER_RECORDINGS)


@pytest.mark.slow
def test_transfer_trains_on_one_dataset_and_adapts_to_a_csv_folder(
    tmp_path, myoarmband_root, csv_root
):
    result = bench(
        tmp_path, "experiment=single", "scenario=transfer", "scenario.train_data=myoarmband",
        "scenario.infer_data=chatemg_csv", f"data.train_root={myoarmband_root}",
        f"data.infer_root={csv_root}", "method=finetune", "classifier=lda",
    )  # fmt: skip
    assert result.returncode == 0, result.stderr[-3000:]
    mlflow.set_tracking_uri(f"sqlite:///{tmp_path}/m.db")
    (run,) = (row for _, row in mlflow.search_runs(experiment_names=["chatemg"]).iterrows())
    assert run["status"] == "FINISHED"
    assert run["tags.dataset"] == "myoarmband->chatemg_csv"
    assert (run["tags.train_dataset"], run["tags.infer_dataset"]) == ("myoarmband", "chatemg_csv")
    client = MlflowClient(tracking_uri=f"sqlite:///{tmp_path}/m.db")
    path = client.download_artifacts(run["run_id"], "results/recordings.csv", str(tmp_path))
    assert sorted(pd.read_csv(path)["subject"]) == ["P01", "P02"]


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("scenario.train_data=nope", "scenario.train_data='nope' is not a data config"),
        ("scenario.infer_filter={subject: P09}", "selects no recording of chatemg_csv"),
    ],
)
def test_transfer_bad_input_is_one_line(tmp_path, myoarmband_root, csv_root, override, message):
    result = bench(
        tmp_path, "experiment=single", "scenario=transfer", f"data.train_root={myoarmband_root}",
        f"data.infer_root={csv_root}", "method=self", "classifier=lda", override,
    )  # fmt: skip
    assert result.returncode == 2
    assert message in result.stderr and "Traceback" not in result.stderr


def test_the_oracle_split_holds_the_first_half_of_the_query_motions_out(recordings):
    recording = recordings[recordings.ids[0]]
    query = recording.motions[1:]
    split = oracle_split(recording)
    assert len(query) == 2 and split.extra == query[:1] and split.test == query[1:]
    one_query_motion = replace(recording, motions=recording.motions[:2])
    assert oracle_split(one_query_motion) is None


class Kept(LDAClassifier):
    """LDA that keeps the windows of each fit."""

    fits: ClassVar[list[tuple[np.ndarray, np.ndarray]]] = []

    def fit(self, x, y):
        Kept.fits.append((np.array(x), np.array(y)))
        return super().fit(x, y)


def test_under_the_oracle_split_every_method_is_scored_on_the_later_part(recordings):
    window = WindowSpec(64, 8)
    for method in (SelfMethod, OracleMethod):
        scored = _cell(recordings, method=method, query=QueryMode.ORACLE_SPLIT).recordings
        assert len(scored) == 8
        for row in scored.itertuples():
            recording = recordings[row.recording]
            test = extract_windows(recording, oracle_split(recording).test, window)
            assert row.n_query == len(test) > 0


def _oracle_cell(recordings, query: QueryMode, seed: int) -> tuple[CellSpec, pd.DataFrame]:
    """The oracle's cell (25 real windows per intent) under ``query``, its fits kept."""
    folds = make_folds(recordings, scenario_for("simulated", "condition"))
    spec = CellSpec(
        OracleMethod, WindowSpec(64, 8), prompt_length=38, n_synthetic=25, seed=seed,
        query=query,
    )  # fmt: skip
    Kept.fits = []
    return spec, run_cell(recordings, folds, spec, make_classifier=Kept).recordings


def test_the_oracle_adds_held_out_real_windows_of_each_intent_never_scored(recordings):
    spec, scored = _oracle_cell(recordings, QueryMode.ORACLE_SPLIT, seed=4)
    assert (scored["n_synthetic"] == 25 * len(INTENTS)).all()  # every intent had 25 to give
    for (x, y), row in zip(Kept.fits, scored.itertuples(), strict=True):
        recording = recordings[row.recording]
        split = oracle_split(recording)
        support = split_support_query(recording, spec.window).support
        assert len(x) == row.n_support + row.n_synthetic
        np.testing.assert_array_equal(x[: len(support)], support.x)
        pool = extract_windows(recording, split.extra, WindowSpec(64, 1, single_intent=True))
        added = x[len(support) :]
        assert {w.tobytes() for w in added} <= {w.tobytes() for w in pool.x}
        test = extract_windows(recording, split.test, spec.window)
        assert not {w.tobytes() for w in added} & {w.tobytes() for w in test.x}
        assert [int((y[len(support) :] == i).sum()) for i in INTENTS] == [25] * 3


def test_per_intent_drawn_gives_an_intent_with_fewer_all_it_has():
    y = np.array([0] * 10 + [1] * 3 + [2] * 6, dtype=np.int8)
    windows = Windows(np.arange(19)[:, None, None] * np.ones((1, 2, 8)), y, np.arange(19))
    drawn = per_intent_drawn(windows, 5, seed=0)
    assert [int((drawn.y == i).sum()) for i in range(3)] == [5, 3, 5]
    assert len(set(drawn.ends)) == 13 and (np.diff(drawn.ends) > 0).all()  # none twice, in order


def test_the_oracle_needs_the_oracle_split(recordings):
    with pytest.raises(ConfigError, match=r"needs scenario\.query=oracle_split or later_oracle"):
        _cell(recordings, method=OracleMethod)


def test_under_the_oracle_split_tstr_has_its_real_reference_on_all_and_pure_windows(
    recordings, few_discriminative_trees
):
    folds = make_folds(recordings, scenario_for("simulated", "condition"))
    spec = CellSpec(
        SyntheticMethod, WindowSpec(64, 8), prompt_length=38, n_synthetic=10, seed=4,
        nrmse_windows=2, nrmse_recordings=0, query=QueryMode.ORACLE_SPLIT,
    )  # fmt: skip
    Kept.fits = []
    scored = run_cell(recordings, folds, spec, Kept, GeneratorSide(Jitter)).recordings
    controls = ["tstr", "trtr", "tstr_real", "tstr_pure", "trtr_pure", "tstr_real_pure"]
    assert scored[controls].apply(lambda c: c.between(0, 1)).all().all()
    (tx, _), (rx, _), (ox, _), _ = Kept.fits[:4]  # TSTR, TRTR, TSTR-real, then the classifier
    assert len(tx) == len(rx) == len(ox) == 30  # the same N: every synthetic window
    recording = recordings[scored["recording"].iloc[0]]
    pool = extract_windows(
        recording, oracle_split(recording).extra, WindowSpec(64, 1, single_intent=True)
    )
    assert {w.tobytes() for w in ox} <= {w.tobytes() for w in pool.x}
    same = replace(spec, query=QueryMode.SAME_RECORDING)
    plain = run_cell(recordings, folds, same, LDAClassifier, GeneratorSide(Jitter)).recordings
    assert plain["tstr_real"].isna().all() and plain["tstr_pure"].between(0, 1).all()


def test_a_new_sessions_oracle_holds_its_first_later_recording_out():
    """query=later_oracle (issue 48 item 1): of a recording's later recordings in its session,
    the first is the oracle's (single-intent windows, never scored), the others are scored."""
    three = simulate(SimulatorConfig(n_subjects=1, recordings_per_condition=3))
    spec, scored = _oracle_cell(three, QueryMode.LATER_ORACLE, seed=1)
    infer = three.select(condition="B")
    sessions = infer.description[["subject", "session"]].drop_duplicates()
    assert len(scored) == len(sessions)
    for (x, _), row in zip(Kept.fits, scored.itertuples(), strict=True):
        first, held, last = infer.select(subject=row.subject, session=row.session).ids
        assert row.recording == first
        test = extract_windows(three[last], three[last].motions, spec.window)
        assert row.n_query == len(test)
        pool = extract_windows(three[held], three[held].motions, WindowSpec(64, 1, True))
        added = {w.tobytes() for w in x[row.n_support :]}
        assert added and added <= {w.tobytes() for w in pool.x}
        assert not added & {w.tobytes() for w in test.x}
    folds = make_folds(three, scenario_for("simulated", "condition"))
    self_scored = run_cell(three, folds, replace(spec, method=SelfMethod), LDAClassifier)
    assert list(self_scored.recordings["n_query"]) == list(scored["n_query"])
    with pytest.raises(ScenarioError, match="two or more later recordings"):
        _cell(recordings_of_two(), method=SelfMethod, query=QueryMode.LATER_ORACLE)


def recordings_of_two():
    return simulate(SimulatorConfig(n_subjects=1, recordings_per_condition=2))
