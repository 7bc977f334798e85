"""The LDA factorial: its cells are the classifier's own LDA where they should be, and its
weight dial draws or repeats the extra windows."""

import numpy as np
import pytest

from chatemg.bench.cell import scored_recordings
from chatemg.bench.methods import SelfMethod
from chatemg.bench.spec import CellSpec, QueryMode
from chatemg.classifiers.base import flatten_scaled
from chatemg.classifiers.linear import LDAClassifier
from chatemg.data.simulated import SimulatorConfig, simulate
from chatemg.protocol.dataset_scenarios import scenario_for
from chatemg.protocol.scenarios import make_folds
from chatemg.protocol.windows import Windows, WindowSpec

from builders import load_benchmark


@pytest.fixture(scope="module")
def item():
    recordings = simulate(SimulatorConfig(n_subjects=2, recordings_per_condition=1))
    folds = make_folds(recordings, scenario_for("simulated", "condition"))
    spec = CellSpec(
        SelfMethod, WindowSpec(64, 8), prompt_length=38, n_synthetic=10,
        query=QueryMode.ORACLE_SPLIT,
    )  # fmt: skip
    return spec, next(iter(scored_recordings(recordings, folds, spec)))


def test_self_and_the_method_are_the_classifiers_own_lda(item):
    module = load_benchmark("lda_factorial")
    spec, scored = item
    cells = {row["cell"]: row for row in module.recording_cells(scored, spec, "oracle", None)}
    support, query = scored.split.support, scored.query
    for cell, windows in (
        (module.SELF, support),
        (
            "means real + extra, covariance real + extra (the method)",
            Windows.concatenate([support, module.extra_windows("oracle", scored, spec, None)], 64),
        ),
    ):
        lda = LDAClassifier(shrinkage="auto").fit(windows.x, windows.y)
        assert cells[cell]["accuracy"] == pytest.approx(np.mean(lda.predict(query.x) == query.y))
    assert cells["weight 1 x real, both from real + extra"]["accuracy"] == pytest.approx(
        cells["means real + extra, covariance real + extra (the method)"]["accuracy"]
    )
    logs = cells["logs"]
    assert 0 < logs["lw_real"] < 1 and 0 < logs["lw_both"] < 1 and logs["variance_ratio"] > 0
    assert flatten_scaled(support.x).shape[1] == 64 * 8


def test_the_weight_dial_draws_a_share_below_one_and_repeats_above():
    module = load_benchmark("lda_factorial")
    y = np.repeat(np.arange(3, dtype=np.int8), 20)
    windows = Windows(np.zeros((60, 4, 8), dtype=np.int16), y, np.arange(60))
    assert np.bincount(module.weighted(windows, 0.1, seed=0).y).tolist() == [2, 2, 2]
    assert np.bincount(module.weighted(windows, 0.3, seed=0).y).tolist() == [6, 6, 6]
    tripled = module.weighted(windows, 3.0, seed=0)
    assert len(tripled) == 180 and (np.bincount(tripled.ends) == 3).all()
