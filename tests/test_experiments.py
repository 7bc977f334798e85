"""Every experiment (``conf/experiment/*.yaml``) sweeps what it names and launches.

As lightning-hydra-template runs each of its experiments for a step, each study here runs the
first job its sweep launches, through the app, shrunk to seconds: the simulator (the public
studies' recordings are not in the repository), two subjects with one adapted to, a few
synthetic windows, two generator steps and one transformer epoch. What stays is each study's
own scenario, method, generator, query and support budget, so a setting that composes but
cannot run fails here.
"""

import pytest
from hydra.core.override_parser.overrides_parser import OverridesParser
from mlflow.tracking import MlflowClient
from omegaconf import OmegaConf

from chatemg.bench.naming import job_name
from chatemg.config import _hydra, compose_job, group_options

from builders import bench, composed, tracking_uri

EXPERIMENTS = group_options("experiment")
GROUPS = {"data", "scenario", "method", "generator", "classifier", "trainer", "cell", "ablation"}
#: Overrides that make any experiment's job a few seconds on a CPU, keeping its protocol.
TINY = (
    "hydra.mode=RUN", "trainer=cpu", "data=simulated", "data.options.n_subjects=2",
    "data.options.recordings_per_condition=2", "++scenario.spec.held_out_subjects=[S1]",
    "window.length=64", "prompt_length=38", "n_synthetic=4", "nrmse_windows=2",
    "nrmse_recordings=1", "quality_samples=2", "tsne_max_iter=250",
    "++budget.transformer_epochs=1", "++budget.generator_train.max_steps=2",
    "++budget.generator_train.batch_size=4", "++budget.generator_train.val_every_steps=1",
    "++budget.generator_train.val_batches=1",
)  # fmt: skip


def sweep_params(experiment: str) -> dict[str, str]:
    params = composed(f"experiment={experiment}").hydra.sweeper.params
    return dict(params or {})  # experiment=single sweeps nothing


def swept(key: str, text: str) -> list[str]:
    """The values a sweep ``key=text`` runs, as Hydra's sweeper expands them (globs too; a
    plain value, which every job gets, as its one value)."""
    with _hydra() as hydra:
        parser = OverridesParser.create(config_loader=hydra.config_loader())
        (override,) = parser.parse_overrides([f"{key}={text}"])
        if not override.is_sweep_override():
            return [override.get_value_element_as_str()]
        return list(override.sweep_string_iterator())


def first_job(experiment: str) -> list[str]:
    """The overrides of the first job the experiment's sweep launches."""
    return [f"{key}={swept(key, text)[0]}" for key, text in sweep_params(experiment).items()]


@pytest.mark.parametrize("experiment", EXPERIMENTS)
def test_every_value_a_sweep_chooses_is_an_option_of_its_group(experiment):
    for key, text in sweep_params(experiment).items():
        group = key.lstrip("+~")
        if group in GROUPS:
            assert set(swept(key, text)) <= set(group_options(group)), (key, text)


def test_a_sweep_that_pairs_generators_runs_each_baseline_once():
    for experiment, bound in (("public", []), ("headroom", ["oracle"]), ("confirm", ["oracle"])):
        cells = swept("+cell", sweep_params(experiment)["+cell"])
        baselines = [c for c in cells if not c.startswith("synthetic_")]
        assert sorted(baselines) == sorted(["finetune", "self", "self_balanced", *bound]), (
            experiment
        )
        assert {"synthetic_chatemg", "synthetic_jitter"} <= set(cells)


def test_the_ablation_sweep_runs_every_point_once():
    points = swept("+ablation", sweep_params("ablation")["+ablation"])
    assert sorted(points) == group_options("ablation") and len(points) == 29


def tiny_job(experiment: str) -> list[str]:
    """The experiment's first job's overrides at the tiny size (composed when its slow test
    runs, not when every worker collects the default suite: 22 compositions, ~5 s a worker)."""
    overrides = [f"experiment={experiment}", *first_job(experiment), *TINY]
    cfg = compose_job(overrides)
    if "by_scenario" in cfg.data:  # data=public routes scenarios to the public datasets
        overrides.append("~data.by_scenario")
    if OmegaConf.select(cfg, "budget.generator_train.snapshot_steps"):  # within the 2 steps
        overrides += [
            "budget.generator_train.snapshot_steps=[0,2]",
            "budget.generator_snapshot=2",
        ]
    return overrides


@pytest.mark.slow
@pytest.mark.parametrize("experiment", EXPERIMENTS)
def test_every_experiment_runs_its_first_job_at_a_tiny_size(experiment, tmp_path):
    """Per experiment, its first job at the tiny size (with the slow suite: a job that trains
    generators takes seconds even at this size)."""
    overrides = tiny_job(experiment)
    result = bench(tmp_path, *overrides)
    assert result.returncode == 0, result.stderr[-3000:]
    (run,) = MlflowClient(tracking_uri(tmp_path)).search_runs(["1"])  # chatemg's experiment
    assert run.info.status == "FINISHED"
    cfg = compose_job(overrides, with_hydra=True)
    assert run.info.run_name == job_name(cfg, cfg.hydra.runtime.choices)
