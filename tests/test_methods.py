"""Each method says what its classifier trains on, and the cell's numbers stay as they were."""

from typing import ClassVar

import numpy as np
import pytest

from chatemg.bench.cell import run_cell, scored_recordings
from chatemg.bench.methods import (
    BalancedSelfMethod,
    FineTuneMethod,
    SelfMethod,
    SyntheticMethod,
    evenly_drawn,
)
from chatemg.bench.spec import Cell, CellSpec, GeneratorSide, TrainingMethod
from chatemg.classifiers.linear import LDAClassifier
from chatemg.data.simulated import SimulatorConfig, simulate
from chatemg.generators.augmentation import Jitter
from chatemg.generators.chatemg import ChatEMGGenerator
from chatemg.generators.networks.model import preset
from chatemg.generators.variational import VariationalGenerator, variational_preset
from chatemg.intents import INTENTS
from chatemg.protocol.dataset_scenarios import scenario_for
from chatemg.protocol.scenarios import make_folds
from chatemg.protocol.windows import Windows, WindowSpec, balanced
from chatemg.synthesis import synthesize

WINDOW = WindowSpec(64, 8)


class Spy(LDAClassifier):
    """LDA that keeps what each ``fit``, ``pretrain`` and ``adapt`` was given."""

    calls: ClassVar[list[tuple[str, np.ndarray, np.ndarray]]] = []

    def fit(self, x, y):
        Spy.calls.append(("fit", np.array(x), np.array(y)))
        return super().fit(x, y)

    def pretrain(self, x, y, groups=None):
        Spy.calls.append(("pretrain", np.array(x), np.array(y)))
        return super().pretrain(x, y, groups)

    def adapt(self, x, y):
        Spy.calls.append(("adapt", np.array(x), np.array(y)))
        return super().adapt(x, y)


@pytest.fixture(scope="module")
def recordings():
    return simulate(SimulatorConfig(n_subjects=2, recordings_per_condition=1))


@pytest.fixture(scope="module")
def folds(recordings):
    return make_folds(recordings, scenario_for("simulated", "condition"))


def spec_for(method: type[TrainingMethod], **fields) -> CellSpec:
    fields = {"n_synthetic": 20, "nrmse_windows": 4, "nrmse_recordings": 1} | fields
    return CellSpec(method, WINDOW, prompt_length=38, quality_samples=2, seed=3, **fields)


def method_and_items(recordings, folds, method: type[TrainingMethod], generators=None):
    spec = spec_for(method)
    items = list(scored_recordings(recordings, folds, spec))
    cell = Cell(recordings, folds, spec, Spy, generators)
    Spy.calls = []
    return method(cell), items


def assert_windows_equal(x, y, windows: Windows) -> None:
    np.testing.assert_array_equal(x, windows.x)
    np.testing.assert_array_equal(y, windows.y)


def test_every_method_config_names_its_class():
    from chatemg.bench.job import method_class
    from chatemg.config import group_options

    from builders import composed

    classes = {
        name: method_class(composed("experiment=single", f"method={name}"))
        for name in group_options("method")
    }
    assert classes["self"] is SelfMethod and classes["synthetic"] is SyntheticMethod
    assert {n for n, c in classes.items() if c.reads_pool} == {"finetune", "synthetic"}


def test_self_trains_a_fresh_classifier_on_the_support_set(recordings, folds):
    method, items = method_and_items(recordings, folds, SelfMethod)
    assert type(method) is SelfMethod
    for item in items[:2]:
        Spy.calls = []
        trained = method.train(item)
        ((kind, x, y),) = Spy.calls
        assert kind == "fit" and trained.n_synthetic == 0
        assert_windows_equal(x, y, item.split.support)


def test_balanced_keeps_every_window_and_tops_each_intent_up_to_the_largest():
    y = np.repeat(np.array(INTENTS, dtype=np.int8), [5, 2, 3])
    x = np.arange(10, dtype=np.int16)[:, None, None] * np.ones((1, 4, 8), dtype=np.int16)
    windows = Windows(x, y, np.arange(10) + 100)
    out = balanced(windows, seed=0)
    assert np.bincount(out.y).tolist() == [5, 5, 5]
    ids = out.x[:, 0, 0]  # each window's identity: its original index
    assert sorted(set(ids.tolist())) == list(range(10))  # the same windows, none new
    assert (np.diff(ids) >= 0).all()  # in the support set's order, copies beside originals
    np.testing.assert_array_equal(out.y, y[ids])  # labels and ends travel with their window
    np.testing.assert_array_equal(out.ends, windows.ends[ids])
    again = balanced(windows, seed=0)
    np.testing.assert_array_equal(again.x, out.x)  # deterministic per seed
    draws = {tuple(balanced(windows, seed).x[:, 0, 0]) for seed in range(10)}
    assert len(draws) > 1  # and the seed picks the copies
    already = Windows(x[:6], np.repeat(np.array(INTENTS[:2], dtype=np.int8), 3), np.arange(6))
    np.testing.assert_array_equal(balanced(already, seed=0).x, already.x)  # nothing to add


def test_evenly_drawn_shares_the_windows_between_intents_as_their_counts_allow():
    y = np.repeat(np.array(INTENTS, dtype=np.int8), [5, 2, 3])
    x = np.arange(10, dtype=np.int16)[:, None, None] * np.ones((1, 4, 8), dtype=np.int16)
    windows = Windows(x, y, np.arange(10) + 100)
    for n, counts in ((6, [[2, 2, 2]]), (8, [[3, 2, 3]]), (9, [[4, 2, 3], [3, 2, 4]])):
        out = evenly_drawn(windows, n, seed=0)
        assert np.bincount(out.y, minlength=3).tolist() in counts
        ids = out.x[:, 0, 0]
        assert len(set(ids.tolist())) == n and (np.diff(ids) > 0).all()  # none twice, in order
        np.testing.assert_array_equal(out.y, y[ids])
        np.testing.assert_array_equal(out.ends, windows.ends[ids])
        np.testing.assert_array_equal(evenly_drawn(windows, n, seed=0).x, out.x)  # seeded
    assert len({tuple(evenly_drawn(windows, 6, s).x[:, 0, 0]) for s in range(10)}) > 1
    np.testing.assert_array_equal(evenly_drawn(windows, 10, seed=3).x, x)  # all: unchanged
    with pytest.raises(ValueError, match="cannot draw 11"):
        evenly_drawn(windows, 11, seed=0)


def test_balanced_self_trains_on_the_support_set_every_intent_equally_often(recordings, folds):
    method, items = method_and_items(recordings, folds, BalancedSelfMethod)
    assert type(method) is BalancedSelfMethod
    item = items[0]
    support = item.split.support
    assert len(set(np.bincount(support.y).tolist())) > 1  # the support set is unbalanced
    method.train(item)
    ((kind, x, y),) = Spy.calls
    counts = np.bincount(y, minlength=len(INTENTS))
    assert kind == "fit" and counts.tolist() == [np.bincount(support.y).max()] * len(INTENTS)
    distinct = np.unique(x.reshape(len(x), -1), axis=0)
    np.testing.assert_array_equal(distinct, np.unique(support.x.reshape(len(support), -1), axis=0))
    assert_windows_equal(x, y, balanced(support, item.seed))  # seeded by the recording
    Spy.calls = []
    method.train(item)
    np.testing.assert_array_equal(Spy.calls[0][1], x)  # the same draw every time


def test_finetune_pretrains_once_per_pool_and_adapts_on_each_support_set(recordings):
    three = simulate(SimulatorConfig(n_subjects=3, recordings_per_condition=1))
    subjects = sorted({r.subject for r in three})
    shared = make_folds(three, scenario_for("simulated", "subject", held_out_subjects=subjects[:2]))
    method, items = method_and_items(three, shared, FineTuneMethod)
    assert type(method) is FineTuneMethod
    assert len({item.fold.name for item in items}) == 2  # two folds, one pool
    for item in items:
        method.train(item)
    kinds = [kind for kind, *_ in Spy.calls]
    assert kinds == ["pretrain"] + ["adapt"] * len(items)
    for (_, x, y), item in zip(Spy.calls[1:], items, strict=True):
        assert_windows_equal(x, y, item.split.support)
    (pretrained,) = method.pretrained_on.values()
    assert pretrained.pretrained_length_ == WINDOW.length  # adapted copies, never itself


def test_synthetic_trains_on_the_support_set_then_the_synthetic_windows(recordings, folds):
    method, items = method_and_items(recordings, folds, SyntheticMethod, GeneratorSide(Jitter))
    assert type(method) is SyntheticMethod
    prepared = method.prepare(items)
    assert prepared.generators_trained == 3 * len(folds)
    assert not prepared.generator_keys[folds[0].name]  # augmentations are never stored
    quality = {}
    for item in items[:2]:
        Spy.calls = []
        trained = method.train(item)
        quality |= trained.quality
        assert (trained.example is not None) == (item.index == 0)  # the sample figure's
        expected = synthesize(
            item.recording, {intent: Jitter() for intent in INTENTS}, 20, WINDOW.length, 38,
            item.seed,
        )  # fmt: skip
        (_, tx, ty), (_, rx, ry), (kind, x, y) = Spy.calls
        assert kind == "fit" and trained.n_synthetic == len(expected) == 20 * len(INTENTS)
        support = item.split.support
        assert_windows_equal(x, y, Windows.concatenate([support, expected], WINDOW.length))
        # the controls, on every recording: N synthetic (TSTR) and N real support (TRTR)
        assert len(support) > len(expected)  # so N is every synthetic window
        assert_windows_equal(tx, ty, expected)
        assert_windows_equal(rx, ry, evenly_drawn(support, len(expected), item.seed))
        assert set(trained.controls) == {"tstr", "trtr"}
    assert set(quality) == {i.label for i in INTENTS}  # from the scored recording
    assert set(method.finish()) == {i.label for i in INTENTS}  # once every recording is in


def test_the_synthetic_method_needs_a_generator(recordings, folds):
    with pytest.raises(ValueError, match="needs a generator"):
        method_and_items(recordings, folds, SyntheticMethod)


# What run_cell gave before the methods were objects (commit 99f2e5b), LDA, seed 3, Jitter for
# the synthetic method; self_balanced's numbers are its own, from when it was added.
BEFORE = {
    SelfMethod: [0.739495798319, 0.786585365854, 0.645491803279, 0.769874476987],
    FineTuneMethod: [0.632352941176, 0.741869918699, 0.637295081967, 0.721757322176],
    SyntheticMethod: [0.716386554622, 0.764227642276, 0.631147540984, 0.734309623431],
    BalancedSelfMethod: [0.733193277311, 0.764227642276, 0.627049180328, 0.740585774059],
}
BEFORE_TSTR = 0.855042016807  # of the first recording, where TSTR was scored then
BEFORE_NRMSE = {"relax": 0.007308335138, "open": 0.009602401113, "close": 0.013631294177}


@pytest.mark.parametrize("method", list(BEFORE), ids=str)
def test_run_cell_gives_the_numbers_it_gave_before(
    recordings, folds, method, few_discriminative_trees
):
    result = run_cell(recordings, folds, spec_for(method), LDAClassifier, GeneratorSide(Jitter))
    table = result.recordings
    assert table["accuracy"].tolist() == pytest.approx(BEFORE[method], abs=1e-11)
    assert table["n_support"].tolist() == [262, 257, 256, 268]
    synthetic = method is SyntheticMethod
    assert table["n_synthetic"].tolist() == [60 * synthetic] * 4
    if synthetic:
        assert table["tstr"].iloc[0] == pytest.approx(BEFORE_TSTR, abs=1e-11)
        assert table["tstr"].between(0, 1).all() and table["trtr"].between(0, 1).all()
        nrmse = {label: [q.nrmse for q in scores] for label, scores in result.quality.items()}
        assert nrmse == {k: pytest.approx([v], abs=1e-11) for k, v in BEFORE_NRMSE.items()}
        assert set(result.discrimination) == {i.label for i in INTENTS}
    else:
        assert table[["tstr", "trtr"]].isna().all().all()
        assert not result.quality and not result.discrimination


def test_what_the_benchmark_asks_a_generator_is_its_interface():
    """Context length, NLL and training result: methods every generator answers."""
    chatemg = ChatEMGGenerator(model=preset("chatemg_tiny"))
    variational = VariationalGenerator(model=variational_preset("chatemg_tiny"))
    assert chatemg.context_length() == preset("chatemg_tiny").block_size
    assert variational.context_length() == variational.model.block_size
    for generator in (chatemg, variational, Jitter()):
        assert generator.training_result() is None  # not trained yet, or nothing to train
    assert Jitter().context_length() is None
    windows = np.zeros((2, 9, 8), dtype=np.int16)
    assert Jitter().nll(windows) is None and variational.nll(windows) is None
