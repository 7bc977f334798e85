"""experiment=scaling and its dose-response: the job grid, and the points, trend, mixed model
and zero crossing the report computes from runs in the shape MLflow gives them.

The runs are constructed frames (:class:`chatemg.report.sweep.Sweep`) whose variants the
report's own :func:`~chatemg.report.sweep.variants` makes from the overrides a job carries,
so nothing trains and nothing is logged.
"""

import itertools
import json

import numpy as np
import pandas as pd
import pytest

from chatemg.config import compose_job
from chatemg.report import dose, dose_fit
from chatemg.report.build import write_report
from chatemg.report.dose import SNAPSHOT, dose_points, dose_summary
from chatemg.report.dose_fit import dose_fits
from chatemg.report.sweep import SETTINGS, Sweep, variants
from test_experiments import sweep_params, swept

STEPS, SEEDS, CLASSIFIERS = (0, 50, 200, 800), (0, 1, 2), ("lda", "rf")
FAMILIES, RUN_SEEDS = ("synthetic_chatemg_conditioned", "synthetic_flow"), (0, 1)  # the sweep's
SUBJECTS = ("A", "B", "C", "D", "E", "F")
SKILL = {0: 0.05, 50: 0.10, 200: 0.20, 800: 0.30}  # a snapshot's energy skill
ANCHORS = {"random_walk": 0.08, "persistence": 0.0, "nearest": -0.2}


@pytest.fixture(autouse=True)
def fewer_resamples(monkeypatch):
    """The bootstrap's 300 refits take a minute a report. These sweeps' gains are linear in
    skill plus a subject offset, so every subject resample refits the same slope: 10 take the
    bootstrap's path as 300 do (0.07 s a mixed-model fit)."""
    monkeypatch.setattr(dose_fit, "RESAMPLES", 10)


def test_the_sweep_is_two_families_of_four_snapshots_by_two_seeds_of_one_run_per_seed():
    params = sweep_params("scaling")
    keys = list(params)
    jobs = [dict(zip(keys, values, strict=True)) for values in
            itertools.product(*(swept(k, params[k]) for k in keys))]  # fmt: skip
    grid = {(j["+cell"], int(j["budget.generator_snapshot"]), int(j["seed"]), j["classifier"])
            for j in jobs}  # fmt: skip
    assert grid == set(itertools.product(FAMILIES, STEPS, RUN_SEEDS, CLASSIFIERS))
    assert len(jobs) == 32
    assert [int(j["seed"]) for j in jobs[:2]] == [0, 1]  # the runs train side by side
    assert [j["+cell"] for j in jobs[:16]] == [FAMILIES[0]] * 16  # one family at a time
    for cell, batch in zip(FAMILIES, (8, 32), strict=True):
        cfg = compose_job(["experiment=scaling", f"+cell={cell}"])
        assert cfg.generator.train.snapshot_steps == list(STEPS) and cfg.generator.snapshot == 800
        assert cfg.generator.train.max_steps == 800 and cfg.generator.train.patience == 1000
        assert cfg.generator.train.batch_size == batch
    assert cfg.scenario.query == "oracle_split" and cfg.report.out == "reports/scaling"


def accuracy(subject: str, index: int) -> float:
    return 0.6 + 0.03 * SUBJECTS.index(subject) + 0.01 * index


def gain_of(skill: float, subject: str, slope: float) -> float:
    """Linear in skill with a subject offset: the mixed model's slope is ``slope``."""
    return -0.05 + slope * skill + 0.01 * SUBJECTS.index(subject)


def quality(skill: float) -> dict[str, float]:
    """Energy, persistence and the real-vs-real reference per intent with
    (persistence - energy) / (persistence - reference) = ``skill``."""
    out = {}
    for intent in ("relax", "open", "close"):
        out |= {f"metrics.energy_persistence/{intent}": 1.0, f"metrics.energy_real/{intent}": 0.5,
                f"metrics.energy/{intent}": 1 - 0.5 * skill}  # fmt: skip
    return (
        out
        | {f"metrics.nll/{i}": 2.0 - skill for i in ("relax", "open", "close")}
        | {f"metrics.nll_floor_momentum/{i}": 2.0 for i in ("relax", "open", "close")}
    )


def dose_sweep(
    slope: float = 0.4, families: tuple[str, ...] = ("chatemg_conditioned",), shift: float = 0.0
) -> Sweep:
    """A scaling sweep's runs: each family's snapshots, the anchors, the oracle and the
    control (a second family's skills sit 0.02 above the first's, its gains ``shift`` off the
    first family's line)."""
    rows, tags, recordings = [], [], []

    def add(run_id, method, generator, classifier, seed, step, metrics, gain):
        rows.append({
            "run_id": run_id, "run_name": run_id, "dataset": "myoarmband", "scenario": "condition",
            "method": method, "generator": generator, "classifier": classifier,
            "simulated": False, "git_sha": "0" * 40, "command": "chatemg-bench experiment=scaling",
            "start_ms": 0, "end_ms": 60_000, "ablation_knob": "", "ablation_value": "",
            **{f"params.{key}": "" for key in SETTINGS}, "params.seed": str(seed),
            SNAPSHOT: str(step), **metrics,
        })  # fmt: skip
        tags.append(json.dumps([f"budget.generator_snapshot={step}"]))
        recordings.extend(
            {"run_id": run_id, "subject": s, "recording": f"{s}/r{i}", "dataset": "myoarmband",
             "scenario": "condition", "accuracy": accuracy(s, i) + gain(s)}
            for s in SUBJECTS for i in range(2)
        )  # fmt: skip

    for classifier in CLASSIFIERS:
        for (index, family), step, seed in itertools.product(enumerate(families), STEPS, SEEDS):
            skill = SKILL[step] + 0.02 * index
            add(f"m-{family}-{classifier}-{step}-{seed}", "synthetic", family, classifier,
                seed, step, quality(skill),
                lambda s, k=skill, o=shift * index: gain_of(k, s, slope) + o)  # fmt: skip
        for generator, skill in ANCHORS.items():
            add(f"a-{classifier}-{generator}", "synthetic", generator, classifier, 0, None,
                quality(skill), lambda s, k=skill: gain_of(k, s, slope))  # fmt: skip
        add(f"o-{classifier}", "oracle", "none", classifier, 0, None, {}, lambda s: 0.03)
        add(f"c-{classifier}", "self_balanced", "none", classifier, 0, None, {}, lambda s: 0.0)
    runs = pd.DataFrame(rows).assign(variant=variants(tags))
    results = pd.DataFrame(recordings).merge(
        runs[["run_id", "variant", "method", "classifier", "generator"]], on="run_id"
    )
    return Sweep("sqlite:///mlflow.db", "chatemg", "dose-test", runs, results, ())


def test_levels_models_and_anchors_carry_their_skill_and_their_gain_per_subject():
    levels, models, anchors = dose_points(dose_sweep())
    assert [p.step for p in levels] == list(STEPS) and len(models) == 12
    assert [p.skill for p in levels] == pytest.approx([SKILL[s] for s in STEPS])
    assert {p.anchor for p in anchors} == {"Random walk", "Persistence", "Nearest", "Oracle (real)"}
    oracle = next(p for p in anchors if p.anchor == "Oracle (real)")
    assert oracle.skill == 1.0 and oracle.gain["rf"]["B"] == pytest.approx(0.03)
    top = levels[-1]
    assert top.gain["lda"]["C"] == pytest.approx(gain_of(SKILL[800], "C", 0.4))
    assert top.nll_gap == pytest.approx(-SKILL[800]) and top.seeds == 3


def test_the_mixed_model_finds_the_slope_and_the_gain_crosses_zero_where_it_must():
    levels, _, _ = dose_points(dose_sweep(slope=0.4))
    (lda, _) = dose_fits(levels)
    assert lda.mixed_model["slope"] == pytest.approx(0.4, abs=1e-6)
    assert lda.mixed_model["slope_ci_low"] > 0 and lda.trend["median_rho"] == pytest.approx(1.0)
    assert lda.trend["p_two_sided"] == pytest.approx(2 / 2 ** len(SUBJECTS))
    # the mean gain -0.05 + 0.025 + 0.4 q is 0 at q = 0.0625
    assert lda.zero_crossing["value"] == pytest.approx(0.025 / 0.4, abs=1e-6)
    assert lda.zero_crossing["ci_low"] <= lda.zero_crossing["value"] <= lda.zero_crossing["ci_high"]


def test_skill_is_one_where_a_generator_scores_as_real_windows_of_its_context_do():
    runs = pd.DataFrame([quality(1.0) | quality(0.0) | {"metrics.energy/open": 0.5}])
    # relax and close at skill 0 (energy = persistence), open at the reference: 1
    assert dose._skill(runs) == pytest.approx(1 / 3)
    no_axis = pd.DataFrame([quality(0.4) | {"metrics.energy_real/relax": 1.2}])
    assert dose._skill(no_axis) == pytest.approx(0.4)  # relax's reference misses persistence
    without = pd.DataFrame([{k: v for k, v in quality(0.4).items() if "energy_real" not in k}])
    assert dose._skill(without) is None


def test_a_crossing_outside_the_measured_skills_is_not_reported_but_its_distance_is():
    levels, _, _ = dose_points(dose_sweep(slope=0.05))
    (lda, _) = dose_fits(levels)
    # the mean gain -0.025 + 0.05 q is 0 at q = 0.5, 0.2 above the highest level (0.30)
    crossing = lda.zero_crossing
    assert crossing["value"] is None and crossing["estimate"] == pytest.approx(0.5, abs=1e-6)
    assert crossing["distance"] == pytest.approx(0.2, abs=1e-6)
    assert "0.20 above the highest measured skill (0.30)" in crossing["reason"]


def test_two_families_share_one_axis_and_each_is_fitted_alone_too(tmp_path):
    sweep = dose_sweep(families=("chatemg_conditioned", "flow"))
    levels, models, _ = dose_points(sweep)
    families = [p.generator for p in levels]  # each family's four levels together
    assert sorted(families) == ["chatemg_conditioned"] * 4 + ["flow"] * 4
    assert families[:4] == [families[0]] * 4 and len(models) == 24
    assert [p.skill for p in levels if p.generator == "flow"] == pytest.approx(
        [SKILL[s] + 0.02 for s in STEPS]
    )
    fits = dose_fits(levels)
    keys = {"lda", "rf"} | {
        f"{c}/{g}" for c in CLASSIFIERS for g in ("chatemg_conditioned", "flow")
    }
    assert {f.key for f in fits} == keys and [f.family for f in fits[:2]] == [None, None]
    assert all(f.mixed_model["slope"] == pytest.approx(0.4, abs=1e-6) for f in fits)
    assert fits[0].n_levels == 8 and fits[2].n_levels == 4
    out = write_report(sweep, tmp_path / "scaling").parent
    numbers = json.loads((out / "report.json").read_text())
    assert set(numbers["zero_crossing"]) == {f.key for f in fits}
    offsets = numbers["family_offset"]  # one line: the families do not differ at equal skill
    assert [o["classifier"] for o in offsets] == list(CLASSIFIERS)
    assert {(o["family"], o["reference"]) for o in offsets} == {(families[-1], families[0])}
    assert all(abs(o["offset"]) < 1e-6 for o in offsets)
    first = " ".join((out / "report.md").read_text().split()[:1500])  # prose is wrapped
    assert "every family's snapshots" in first and "Each family alone:" in first
    assert "Flow matching, LDA: slope +40.0" in first


def test_a_family_off_the_first_familys_line_is_measured_at_equal_skill():
    levels, _, _ = dose_points(dose_sweep(families=("chatemg_conditioned", "flow"), shift=-0.05))
    offsets = dose_fit.family_offsets(levels)
    assert len(offsets) == 2 and {o.reference for o in offsets} == {levels[0].generator}
    for offset in offsets:  # the flow's gains lie 0.05 below, whichever family is the first
        expected = -0.05 if offset.family == "flow" else 0.05
        assert offset.offset == pytest.approx(expected, abs=1e-6)
        assert offset.ci_low <= expected + 1e-6 and offset.ci_high >= expected - 1e-6
    assert dose_fit.family_offsets(dose_points(dose_sweep())[0]) == []  # one family: no offset


def test_a_flat_dose_response_has_no_zero_crossing_and_says_why():
    levels, _, _ = dose_points(dose_sweep(slope=0.0))
    (lda, _) = dose_fits(levels)
    assert lda.zero_crossing["value"] is None
    assert "includes 0" in lda.zero_crossing["reason"]


def test_a_scaling_sweeps_report_opens_with_its_dose_response(tmp_path):
    out = write_report(dose_sweep(), tmp_path / "scaling").parent
    numbers = json.loads((out / "report.json").read_text())
    anchors = {p["anchor"] for p in numbers["points"] if p["anchor"]}
    assert anchors == {"Random walk", "Persistence", "Nearest", "Oracle (real)"}
    assert len([p for p in numbers["points"] if p["seed"] is not None]) == 12
    assert set(numbers["trend"]) == set(numbers["mixed_model"]) == set(CLASSIFIERS)
    assert numbers["zero_crossing"]["lda"]["value"] == pytest.approx(0.0625, abs=1e-6)
    summary = numbers["summary"]
    assert len(summary) == 2 * (len(STEPS) + 4) and all("verdict" in e for e in summary)
    first = "\n".join((out / "report.md").read_text().splitlines()[:40])
    assert "Dose-response over the trained generator's snapshots" in first
    assert "](figures/dose.png)" in first and "| Verdict |" in first
    levels, _, anchors = dose_points(dose_sweep())
    rows = dose_summary(levels, anchors, 0.02)
    expected = np.median([gain_of(0.05, s, 0.4) for s in SUBJECTS])
    assert rows[0]["estimate"] == pytest.approx(expected, abs=0.01)


def test_the_sweep_loader_keeps_the_snapshot_param_the_dose_response_reads():
    """The loader keeps the SETTINGS params only; a dose read off a param it drops finds no
    snapshot in a real sweep (the first scaling sweep's report had no dose-response)."""
    assert SNAPSHOT.removeprefix("params.") in SETTINGS
