"""TSTR's ceiling: the windows each row trains on, and the benchmark's JSON line."""

import json

import numpy as np

from chatemg.bench.cell import scored_recordings
from chatemg.bench.methods import SelfMethod
from chatemg.bench.spec import CellSpec
from chatemg.data.simulated import SimulatorConfig, simulate
from chatemg.protocol.dataset_scenarios import scenario_for
from chatemg.protocol.scenarios import make_folds
from chatemg.protocol.windows import WindowSpec

from builders import load_benchmark


def test_single_intent_windows_hold_one_intent_and_persistence_holds_the_prompts_last_step():
    module = load_benchmark("tstr_ceiling")
    recordings = simulate(SimulatorConfig(n_subjects=2, recordings_per_condition=1))
    folds = make_folds(recordings, scenario_for("simulated", "condition"))
    spec = CellSpec(method=SelfMethod, window=WindowSpec(64, 8), prompt_length=38)
    item = next(iter(scored_recordings(recordings, folds, spec)))
    sets = module.training_sets(item, spec, stored=None)
    pure, held = sets["single_intent"], sets["persistence"]
    assert set(sets) == {"support", "single_intent", "persistence"}
    assert len(pure) and set(np.unique(pure.y)) == {0, 1, 2}
    np.testing.assert_array_equal(held.x[:, :38], pure.x[:, :38])  # the prompt is real
    assert (held.x[:, 38:] == held.x[:, 37:38]).all()  # then its last step, held
    assert (sets["support"].x.shape[1:]) == pure.x.shape[1:] == (64, 8)


def test_benchmark_prints_one_json_line_of_accuracies(capsys):
    argv = ["--experiment", "default", "--scenario", "condition", "--classifier", "lda"]
    load_benchmark("tstr_ceiling").main(argv)
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert result["dataset"] == "simulated" and result["n_subjects"] >= 2
    for name in ("support", "single_intent", "persistence"):
        assert 0.0 <= result[f"{name}/accuracy"] <= 1.0
        assert 0.0 <= result[f"{name}/accuracy_pure"] <= 1.0
    assert "synthetic/accuracy" not in result  # only with a run's store and keys
