"""experiment=scaling and its report section: the job grid the config sweeps, and the points,
gains and rank correlation the report computes from runs in the shape MLflow gives it.

The runs are constructed frames (:class:`chatemg.report.sweep.Sweep`), their variants made by
the report's own :func:`~chatemg.report.sweep.variants` from the overrides a job of the sweep
carries, so nothing trains and nothing is logged.
"""

import itertools
import json

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from chatemg.config import compose_job
from chatemg.report.build import write_report
from chatemg.report.document import Paragraph, to_markdown
from chatemg.report.scaling import (
    MIN_MODELS,
    SEED_PARAM,
    STEPS_PARAM,
    rank_correlations,
    scaling_points,
    scaling_section,
)
from chatemg.report.sweep import SETTINGS, Sweep, variants
from test_experiments import sweep_params, swept

SIZES, STEPS, SEEDS, CLASSIFIERS = ("cpu", "small"), (100, 200, 400), (0, 1), ("lda", "rf")
SUBJECTS = {"subject0": 1, "subject1": 3, "subject2": 2}  # recordings each: unequal on purpose


def test_the_sweep_is_two_sizes_by_three_budgets_by_two_seeds_and_the_balanced_control():
    params = sweep_params("scaling")
    keys = list(params)
    jobs = [dict(zip(keys, values, strict=True)) for values in
            itertools.product(*(swept(k, params[k]) for k in keys))]  # fmt: skip
    synthetic = {
        (j["scaling.size"], int(j["budget.generator_train.max_steps"]), int(j["seed"]),
         j["classifier"])
        for j in jobs if j["+cell"] == "synthetic_chatemg_conditioned"
    }  # fmt: skip
    assert synthetic == set(itertools.product(SIZES, STEPS, SEEDS, CLASSIFIERS))
    controls = {(j["classifier"], int(j["seed"])) for j in jobs if j["+cell"] == "self_balanced"}
    assert controls == set(itertools.product(CLASSIFIERS, SEEDS))
    assert {j["+cell"] for j in jobs} == {"synthetic_chatemg_conditioned", "self_balanced"}
    assert {j["scenario"] for j in jobs} == {"session"} and len(jobs) == 48


@pytest.mark.parametrize(("size", "shape"), [("small", (2, 32)), ("cpu", (4, 64))])
def test_a_size_shapes_the_conditioned_generator_on_publics_session_settings(size, shape):
    cfg = compose_job(["experiment=scaling", "+cell=synthetic_chatemg_conditioned",
                       f"scaling.size={size}"], with_hydra=True)  # fmt: skip
    public = compose_job(["experiment=public", "scenario=session"])
    assert cfg.hydra.runtime.choices.generator == "chatemg_conditioned"
    assert (cfg.generator.model.n_layer, cfg.generator.model.n_embd) == shape
    assert cfg.scenario.name == "session" and cfg.report.out == "reports/scaling"
    held_out = cfg.data.by_scenario.session.spec.held_out_subjects
    assert len(held_out) == 8 and held_out == public.data.by_scenario.session.spec.held_out_subjects
    for key in ("window", "scenario", "n_synthetic", "nrmse_windows", "budget", "trainer"):
        assert cfg[key] == public[key], key


def overrides(cell: str, classifier: str, size: str, steps: int, seed: int) -> str:
    """A job's overrides as its ``overrides`` tag holds them (the sweep's order)."""
    return json.dumps([
        "experiment=scaling", f"+cell={cell}", f"classifier={classifier}", "scenario=session",
        f"budget.generator_train.max_steps={steps}", f"scaling.size={size}", f"seed={seed}",
    ])  # fmt: skip


def model_quality(size: str, steps: int, seed: int) -> dict[str, float]:
    """Per-intent quality metrics of one model: bigger and longer-trained models come closer
    to their floors (nll - momentum floor = 0.1 - steps / 2000 - 0.05 for the cpu size)."""
    gap = 0.1 - steps / 2000 - (0.05 if size == "cpu" else 0.0) + 0.001 * seed
    metrics = {}
    for i, intent in enumerate(("relax", "open", "close")):
        metrics |= {
            f"metrics.nll/{intent}": 2.0 + i + gap,
            f"metrics.nll_floor_momentum/{intent}": 2.0 + i,
            f"metrics.nll_floor/{intent}": 2.1 + i,
            f"metrics.energy/{intent}": 0.1 + gap + 0.01 * i,
        }
    return metrics


def gain_of(size: str, steps: int, seed: int, classifier: str) -> float:
    """The constructed gain: larger for closer models, with a kink so ranks are not perfect."""
    base = 0.01 * steps / 100 + (0.02 if size == "cpu" else 0.0) + 0.003 * seed
    return base + (0.015 if (steps, classifier) == (200, "rf") else 0.0)


def control_accuracy(classifier: str, seed: int, subject: str, index: int) -> float:
    return 0.5 + 0.05 * (classifier == "rf") + 0.01 * seed + 0.02 * int(subject[-1]) + 0.03 * index


def recording_rows(run_id: str, classifier: str, seed: int, shift: float) -> list[dict]:
    """A run's results: the control's accuracy on each recording, plus ``shift``."""
    return [
        {"run_id": run_id, "subject": subject, "recording": f"{subject}/r{i}", "dataset": "ciil",
         "scenario": "session", "accuracy": control_accuracy(classifier, seed, subject, i) + shift}
        for subject, n in SUBJECTS.items() for i in range(n)
    ]  # fmt: skip


def run_row(run_id: str, method: str, classifier: str, steps: int, seed: int, metrics) -> dict:
    """One run as :func:`chatemg.report.sweep.load_sweep` tabulates it."""
    return {
        "run_id": run_id, "run_name": f"session/{method}/{classifier} {run_id}",
        "dataset": "ciil", "scenario": "session", "method": method,
        "generator": "chatemg_conditioned" if method == "synthetic" else "none",
        "classifier": classifier, "simulated": False, "git_sha": "0" * 40,
        "command": "chatemg-bench experiment=scaling", "start_ms": 0, "end_ms": 60_000,
        "ablation_knob": "", "ablation_value": "", "generator_has_weights": method == "synthetic",
        **{f"params.{key}": "" for key in SETTINGS}, STEPS_PARAM: str(steps), SEED_PARAM: str(seed),
        **metrics,
    }  # fmt: skip


def scaling_sweep(models: list[tuple[str, int, int]], momentum: bool = True) -> Sweep:
    """The sweep's runs for ``models`` (size, steps, seed): a synthetic run per classifier,
    and the balanced-Self control per classifier and seed under each model's size and steps,
    as the product sweep runs it. ``momentum=False``: runs from before the momentum floor."""
    rows, tags, recordings = [], [], []
    for (size, steps, seed), classifier in itertools.product(models, CLASSIFIERS):
        quality = model_quality(size, steps, seed)
        if not momentum:
            quality = {k: v for k, v in quality.items() if "momentum" not in k}
        quality["metrics.tstr"] = 0.4 + steps / 1000
        gain = gain_of(size, steps, seed, classifier)
        for cell, metrics in (("synthetic_chatemg_conditioned", quality), ("self_balanced", {})):
            run_id = f"{cell}-{size}-{steps}-{seed}-{classifier}"
            method = "synthetic" if cell.startswith("synthetic") else cell
            rows.append(run_row(run_id, method, classifier, steps, seed, metrics))
            tags.append(overrides(cell, classifier, size, steps, seed))
            shift = gain if method == "synthetic" else 0.0
            recordings += recording_rows(run_id, classifier, seed, shift)
    runs = pd.DataFrame(rows).assign(variant=variants(tags))
    results = pd.DataFrame(recordings).merge(runs[["run_id", "variant", "method", "classifier",
                                                   "generator"]], on="run_id")  # fmt: skip
    return Sweep("sqlite:///mlflow.db", "chatemg", "scaling-test", runs, results, ())


MODELS = list(itertools.product(SIZES, STEPS, SEEDS))


def test_one_point_per_model_with_its_quality_and_its_gain_over_balanced_self():
    points = scaling_points(scaling_sweep(MODELS))
    assert [(p.size, p.steps, p.seed) for p in points] == sorted(MODELS)
    point = next(p for p in points if (p.size, p.steps, p.seed) == ("small", 200, 1))
    assert point.nll_gap == pytest.approx(0.1 - 0.1 + 0.001) and point.floor == "nll_floor_momentum"
    assert point.energy == pytest.approx(0.001 + 0.11)
    assert point.tstr == pytest.approx({"lda": 0.6, "rf": 0.6})
    # by hand: each subject's mean synthetic accuracy minus its mean control, then the mean
    # over the three subjects (subject1's three recordings count as one subject)
    for classifier in CLASSIFIERS:
        by_subject = []
        for subject, n in SUBJECTS.items():
            control = [control_accuracy(classifier, 1, subject, i) for i in range(n)]
            synthetic = [a + gain_of("small", 200, 1, classifier) for a in control]
            by_subject.append(np.mean(synthetic) - np.mean(control))
        assert point.gain[classifier] == pytest.approx(np.mean(by_subject))
    assert len(point.run_ids) == 2


def test_without_the_momentum_floor_the_gap_is_to_the_one_step_floor_and_says_so():
    point, _ = scaling_points(scaling_sweep([("cpu", 400, 0), ("small", 400, 0)], momentum=False))
    assert point.floor == "nll_floor" and point.size == "cpu"
    assert point.nll_gap == pytest.approx(0.1 - 0.2 - 0.05 - 0.1)


def test_the_rank_correlation_is_spearmans_with_a_bootstrap_interval(tmp_path):
    points = scaling_points(scaling_sweep(MODELS))
    correlations = rank_correlations(points)
    assert [c.classifier for c in correlations] == list(CLASSIFIERS)
    for c in correlations:
        gaps = [p.nll_gap for p in points]
        expected = stats.spearmanr(gaps, [p.gain[c.classifier] for p in points]).statistic
        assert c.n_models == 12 and c.rho == pytest.approx(expected)
        assert c.ci_low <= c.rho <= c.ci_high and "bootstrap" in c.interval_method
    assert correlations[0].rho < -0.8  # the constructed models gain more the closer they are
    markdown = to_markdown(scaling_section(points, correlations, tmp_path))
    assert f"RF ρ = {correlations[1].rho:+.2f}" in markdown and "over 12 models" in markdown
    assert markdown.count("\n| cpu |") + markdown.count("\n| small |") == 12


def test_a_scaling_sweeps_report_holds_points_figure_and_sentence(tmp_path):
    models = [("cpu", 100, 0), ("small", 100, 0), ("small", 400, 0)]
    out = write_report(scaling_sweep(models), tmp_path / "scaling").parent
    numbers = json.loads((out / "report.json").read_text())
    assert len(numbers["points"]) == 3
    for point in numbers["points"]:
        assert {"size", "steps", "seed", "nll_gap", "floor", "energy", "tstr", "gain"} <= set(point)
        assert set(point["gain"]) == set(point["tstr"]) == set(CLASSIFIERS)
    assert [c["classifier"] for c in numbers["correlation"]] == list(CLASSIFIERS)
    markdown = (out / "report.md").read_text()
    assert "## Dose-response: downstream gain against generator quality" in markdown
    lda = numbers["correlation"][0]
    assert f"LDA ρ = {lda['rho']:+.2f} [{lda['ci_low']:+.2f}, {lda['ci_high']:+.2f}]" in markdown
    assert (out / "figures" / "scaling.png").stat().st_size > 5_000


def test_under_three_models_the_section_refuses_in_one_line(tmp_path):
    points = scaling_points(scaling_sweep([("cpu", 100, 0), ("small", 100, 0)]))
    blocks = scaling_section(points, rank_correlations(points), tmp_path)
    (refusal,) = [b for b in blocks if isinstance(b, Paragraph)]
    assert len(points) < MIN_MODELS and rank_correlations(points) == []
    assert refusal.text.startswith("No relationship is stated: 2 trained model(s)")
    assert "\n" not in refusal.text and "Spearman" not in to_markdown(blocks)
    assert not (tmp_path / "figures").exists()


def test_a_sweep_that_varies_no_size_has_no_scaling_section():
    """One size is no dose-response over sizes, and its variants do not name it."""
    sweep = scaling_sweep([("cpu", 100, 0), ("cpu", 400, 0)])
    assert set(sweep.runs["variant"]) == {
        f"budget.generator_train.max_steps={s}" for s in (100, 400)
    }
    assert scaling_points(sweep) == []
