"""The fidelity measures on continuations whose answers are known by hand, and where the report
and the samples figure show them."""

import dataclasses
import math
from types import SimpleNamespace

import numpy as np
import pytest

from chatemg.bench.figures import prompt_pairs, samples_figure
from chatemg.generators.scoring.fidelity import PER_CHANNEL, continuation_fidelity
from chatemg.protocol.windows import Windows
from chatemg.report.display import Display
from chatemg.report.document import Paragraph
from chatemg.report.fidelity import SAMPLES_ARTIFACT, fidelity_grid, fidelity_section
from chatemg.report.quality import QualityRow
from chatemg.tracking import job_run

from builders import tracking_uri

PROMPT = 20


def _noisy(n: int, length: int, seed: int) -> np.ndarray:
    """Random walks ``(n, length, 8)`` around distinct channel levels, channels 0 and 1
    moving together, the others independently."""
    rng = np.random.default_rng(seed)
    steps = rng.normal(0, 3, (n, length, 8))
    steps[..., 1] = 0.9 * steps[..., 0] + 0.3 * steps[..., 1]
    return 100 + 80 * np.arange(8) + np.cumsum(steps, axis=1)


def test_a_ramp_after_a_flat_prompt_has_the_drift_level_and_steps_of_the_ramp():
    real = np.full((4, 40, 8), 100.0)
    generated = real.copy()
    generated[:, PROMPT:] += 2.0 * np.arange(1, 21)[:, None]  # +2 a step from the prompt's end
    out = continuation_fidelity(real, generated, PROMPT)
    assert out["drift"] == pytest.approx(2.0 * 19)  # first generated step to the last
    assert out["level"] == pytest.approx(21.0)  # mean of 2, 4, .., 40 above the prompt
    assert out["step_size"] == pytest.approx(2.0) and out["boundary_jump"] == pytest.approx(2.0)
    assert out["level_error"] == pytest.approx(21.0)
    assert out["drift_real"] == 0.0 and out["level_real"] == 0.0 and out["step_size_real"] == 0.0
    assert out["ks_changes"] == 1.0  # every change +2 against every change 0
    assert math.isnan(out["ac1_changes_real"])  # a constant continuation has no autocorrelation


def test_a_continuation_that_returns_to_the_pools_level_reverts_fully():
    levels = np.linspace(100, 600, 6)[:, None, None]  # six patients' prompts, all channels
    real = np.broadcast_to(levels, (6, 40, 8)).copy()  # each stays where its prompt is
    generated = real.copy()
    generated[:, PROMPT:] = 300.0  # every continuation goes to the pool's level
    out = continuation_fidelity(real, generated, PROMPT, pool_level=np.full(8, 300.0))
    assert out["reversion"] == pytest.approx(1.0) and out["reversion_real"] == 0.0
    assert math.isnan(continuation_fidelity(real, generated, PROMPT)["reversion"])


def test_two_identical_sets_differ_in_nothing():
    real = _noisy(30, 60, seed=0)
    out = continuation_fidelity(real, np.stack([real, real], axis=1), PROMPT)
    assert out["ks_changes"] == 0.0
    assert out["corr_distance"] == pytest.approx(0.0, abs=1e-12)
    assert out["corr_distance_changes"] == pytest.approx(0.0, abs=1e-12)
    assert out["level_error"] == 0.0 < out["level_error_rolled"]
    for name in ("level", "drift", "std", "ac1", "ac10", "ac1_changes", "step_size"):
        assert out[name] == pytest.approx(out[f"{name}_real"])
    assert out["cross_corr_changes"] == pytest.approx(out["cross_corr_changes_real"])
    assert set(PER_CHANNEL) <= {k.removesuffix("_per_channel") for k in out}


def test_swapped_channels_show_in_the_correlations_and_the_level_of_those_channels():
    real = _noisy(30, 60, seed=1)
    generated = real.copy()
    generated[:, PROMPT:, [0, 2]] = real[:, PROMPT:, [2, 0]]  # channel 0's move pairs with 1's
    out = continuation_fidelity(real, generated, PROMPT)
    assert out["corr_distance"] > 0.5 and out["corr_distance_changes"] > 0.5
    errors = out["level_error_per_channel"]
    assert errors[[0, 2]].min() > 100 and errors[[1, 3, 4, 5, 6, 7]].max() == 0.0


def test_the_lag_one_autocorrelation_of_ar1_changes_is_its_coefficient():
    rng = np.random.default_rng(2)
    noise = rng.normal(0, 1, (200, 120, 8))
    changes = np.zeros_like(noise)
    for t in range(1, noise.shape[1]):
        changes[:, t] = 0.5 * changes[:, t - 1] + noise[:, t]
    real = 500 + np.cumsum(changes, axis=1)
    independent = 500 + np.cumsum(noise, axis=1)
    out = continuation_fidelity(real, independent, PROMPT)
    assert out["ac1_changes_real"] == pytest.approx(0.5, abs=0.03)
    # 0.5 ** 10 is 0.001; demeaning 100-step windows biases the estimate by about -3 / 100
    assert out["ac10_changes_real"] == pytest.approx(0.0, abs=0.05)
    assert out["ac1_changes"] == pytest.approx(0.0, abs=0.03)
    assert out["step_size"] < out["step_size_real"]  # sd 1 against 1 / sqrt(1 - 0.25)


def test_fidelity_refuses_unpaired_sets_and_a_continuation_of_one_step():
    with pytest.raises(ValueError, match="alike"):
        continuation_fidelity(np.zeros((3, 40, 8)), np.zeros((2, 40, 8)), PROMPT)
    with pytest.raises(ValueError, match="two generated steps"):
        continuation_fidelity(np.zeros((3, 21, 8)), np.zeros((3, 21, 8)), PROMPT)


def test_the_samples_figure_pairs_each_prompt_with_the_real_window_it_was_cut_from():
    rng = np.random.default_rng(3)
    support = Windows(rng.integers(0, 1000, (3, 40, 8)), np.ones(3, np.int8), np.zeros(3))
    made = support.x[[2, 2, 0]].copy()  # two completions of window 2's prompt, one of 0's
    made[:, PROMPT:] = 0
    stray = rng.integers(0, 1000, (1, 40, 8))  # a prompt from a window that left the intent
    synthetic = Windows(np.concatenate([stray, made]), np.ones(4, np.int8), np.zeros(4))
    pairs = prompt_pairs(support, synthetic, 1, PROMPT, n=5)
    assert [p[0] is None for p in pairs] == [False, False, True]  # matched first, once each
    np.testing.assert_array_equal(pairs[0][0], support.x[2])
    np.testing.assert_array_equal(pairs[1][0], support.x[0])
    np.testing.assert_array_equal(pairs[0][1], made[0])
    assert prompt_pairs(support, synthetic, 2, PROMPT, n=5) == []  # no close prompt


def _quality_row(values: dict, generator: str = "chatemg", run_id: str = "run") -> QualityRow:
    """A CIIL session row of ``values``, its classifier scores (TSTR, ...) empty."""
    named = {"dataset": "ciil", "scenario": "session", "variant": "", "generator": generator}
    named |= {"run_id": run_id, "values": values}
    return QualityRow(
        **named, **{f.name: {} for f in dataclasses.fields(QualityRow) if f.name not in named}
    )


def test_the_report_table_bolds_a_matching_ac1_and_an_nll_below_the_momentum_floor():
    values = {
        "fidelity/ac1_changes": {"open": 0.30, "close": 0.01},
        "fidelity/ac1_changes_real": {"open": 0.35, "close": 0.40},
        "nll": {"open": 2.0, "close": 2.6},
        "nll_floor_momentum": {"open": 2.2, "close": 2.4},
    }
    for metric in ("step_size", "step_size_real", "std", "std_real", "ks_changes"):
        values[f"fidelity/{metric}"] = {"open": 1.0, "close": 1.0}
    row = _quality_row(values)
    header, body = fidelity_grid([row], Display())
    assert [cells[3].text for cells in body] == ["open", "close"]  # relax logged nothing
    ac1, nll = header.index("AC1 changes"), header.index("NLL (momentum floor)")
    assert [cells[ac1].bold for cells in body] == [True, False]
    assert body[0][ac1].text == "0.30 / 0.35"
    assert [cells[nll].bold for cells in body] == [True, False]
    assert body[1][header.index("Corr. dist.")].text == "–"  # not logged


def test_the_report_names_each_datasets_samples_panel_in_its_chatemg_run(tmp_path, monkeypatch):
    """The panel stays in MLflow with the other per-run panels; the report names the run."""
    monkeypatch.chdir(tmp_path)  # the runs' artifacts land beside the test's database
    uri = tracking_uri(tmp_path)
    support = Windows(np.full((3, 40, 8), 100, np.int16), np.arange(3, dtype=np.int8), np.zeros(3))
    with job_run(uri, "fidelity", "synthetic-chatemg", {}) as run:
        run.log_figure(samples_figure(support, support, PROMPT, "t"), SAMPLES_ARTIFACT)
    values = {"fidelity/step_size": {"open": 1.0}}
    rows = [_quality_row(values, generator="jitter", run_id="no-such-run")]
    rows.append(_quality_row(values, run_id=run.run_id))
    blocks = fidelity_section(
        SimpleNamespace(tracking_uri=uri), rows, tmp_path / "report", Display()
    )
    (named,) = [b for b in blocks if isinstance(b, Paragraph)]
    assert f"ciil: run {run.run_id}." in named.text  # ChatEMG's, not jitter's
    assert SAMPLES_ARTIFACT in named.text and not (tmp_path / "report").exists()
    without_panel = [_quality_row(values, run_id="no-such-run")]
    no_panel = fidelity_section(
        SimpleNamespace(tracking_uri=uri), without_panel, tmp_path, Display()
    )
    assert not [b for b in no_panel if isinstance(b, Paragraph)]
    assert fidelity_section(SimpleNamespace(tracking_uri=uri), [], tmp_path, Display()) == []
