"""The config groups made, not written (cell, ablation), and the one way an experiment sets its
generators' training budget and context."""

import functools
from pathlib import Path

import pytest
from hydra.utils import instantiate

from chatemg.bench.job import generator_config
from chatemg.conf import options  # importing it makes the groups (before listing)
from chatemg.config import group_option, group_options
from chatemg.report.sweep import variants

from builders import composed

EXPERIMENTS = group_options("experiment")


@functools.cache
def trained_generators() -> list[str]:
    """The generators that train (a ``train`` node): the ones a budget and a context apply to.
    Composed when a test asks, once per process, not while each xdist worker collects (11
    compositions, ~3 s)."""
    return [g for g in group_options("generator") if "train" in group_option("generator", g)]


@pytest.mark.parametrize("cell", group_options("cell"))
def test_a_cell_is_a_method_and_for_a_method_that_takes_one_its_generator(cell):
    cfg = composed("experiment=single", f"+cell={cell}")
    choices = cfg.hydra.runtime.choices
    paired = cell.startswith("synthetic_")  # the one method whose file says takes_generator
    generator = cell.removeprefix("synthetic_") if paired else "chatemg"  # bench.yaml's
    assert (choices.method, choices.generator) == ("synthetic" if paired else cell, generator)
    assert cfg.method.name == choices.method
    assert bool(cfg.method.get("takes_generator")) == (choices.method == "synthetic")


def test_the_cells_are_every_method_and_the_synthetic_method_with_every_generator():
    expected = {*options("method"), *(f"synthetic_{g}" for g in options("generator"))}
    assert set(group_options("cell")) == expected


def test_a_cell_override_chooses_the_cell_and_is_no_variant():
    runs = ['["+cell=self", "classifier=lda"]', '["+cell=synthetic_jitter", "classifier=rf"]']
    assert variants(runs) == ["", ""]
    points = ['["+ablation=top_k_50"]', '["+ablation=reference_self"]']
    assert variants(points) == ["ablation=top_k_50", "ablation=reference_self"]


@pytest.fixture(scope="module")
def ablation_baseline():
    return composed("experiment=ablation")


@pytest.mark.parametrize("option", group_options("ablation"))
def test_each_ablation_point_sets_the_knob_it_names(option, ablation_baseline):
    cfg = composed("experiment=ablation", f"+ablation={option}")
    assert f"{cfg.ablation.knob}_{cfg.ablation.value}" == option
    changed = {
        key
        for key in ("prompt_length", "n_synthetic", "method", "generator")
        if cfg[key] != ablation_baseline[key]
    }
    baseline_values = {"rotation_on", "flip_off", "temperature_0.8", "top_k_200"}
    baseline_values |= {"prompt_38", "n_synthetic_100", "size_cpu", "value_embedding_smooth"}
    baseline_values |= {"step_prior_momentum"}
    assert bool(changed) == (option not in baseline_values), changed


def test_an_ablation_point_makes_the_config_its_old_file_made():
    """kl_weight_0.1 was ``override /generator: variational`` + ``generator.model.kl_weight``."""
    cfg = composed("experiment=ablation", "+ablation=kl_weight_0.1")
    assert cfg.hydra.runtime.choices.generator == "variational"
    assert cfg.generator.model.kl_weight == 0.1 and cfg.ablation.value == "0.1"
    none = composed("experiment=ablation", "+ablation=top_k_none")
    assert none.generator.top_k is None and none.ablation.value == "none"


def check_budget_and_window(cfg, generator: str) -> None:
    built = instantiate(generator_config(cfg))
    budget = cfg.budget.generator_train
    assert {key: getattr(built.train, key) for key in budget} == dict(budget), generator
    assert built.model.block_size == cfg.window.length, generator


@pytest.mark.parametrize("experiment", EXPERIMENTS)
def test_an_experiments_budget_and_window_reach_its_generator(experiment):
    # every experiment is a case and the ones that cut no training skip: which ones do is
    # known only composed, and composing each while collecting cost every worker ~5 s
    cfg = composed(f"experiment={experiment}")
    if "generator_train" not in cfg.get("budget", {}):
        pytest.skip(f"experiment={experiment} sets no generator training budget")
    generator = cfg.hydra.runtime.choices.generator
    if "train" not in cfg.generator:  # its own generator does not train: the default one
        generator = "chatemg"
        cfg = composed(f"experiment={experiment}", f"generator={generator}")
    check_budget_and_window(cfg, generator)


def test_a_budget_and_window_reach_every_generator_that_trains():
    """Every training generator under one budgeted experiment. With the test above (every
    experiment's budget reaches its generator) the two factors are covered without their cross
    product, ~70 compositions of ~0.3 s each: the budget is the experiment's, and whether it
    reaches a train node is the generator's."""
    for generator in trained_generators():
        check_budget_and_window(composed("experiment=public", f"generator={generator}"), generator)


def test_the_flow_model_takes_its_own_budget_where_an_experiment_sets_one():
    """experiment=families trains ChatEMG at the confirmatory 400 x 8 and the flow model at
    budget.flow_train (its yaml's 1200 x 32), each read from its own node."""
    flow = instantiate(generator_config(composed("experiment=families", "generator=flow")))
    joint = composed("experiment=families", "generator=chatemg_joint")
    assert (flow.train.max_steps, flow.train.batch_size) == (1200, 32)
    check_budget_and_window(joint, "chatemg_joint")


def test_a_generator_keeps_its_recipe_where_no_experiment_sets_a_budget():
    cfg = composed("experiment=single", "generator=chatemg_tiny")
    built = instantiate(generator_config(cfg))
    assert (built.train.max_steps, built.train.batch_size, built.model.block_size) == (30, 16, 256)


def test_an_augmentation_composes_in_a_sweep_that_sets_a_training_budget():
    cfg = composed("experiment=public", "+cell=synthetic_jitter")
    assert cfg.budget.generator_train.max_steps == 400
    node = generator_config(cfg)
    assert "train" not in node and "model" not in node
    assert instantiate(node).sigma == cfg.generator.sigma


#: The groups written as files, each option of which conf/README.md names.
WRITTEN = ("data", "scenario", "method", "generator", "classifier", "trainer", "experiment")


@pytest.mark.parametrize("group", [*WRITTEN, "designs"])
def test_the_config_readme_names_every_option(group):
    """A newcomer reads the options in conf/README.md: a new yaml is named there too."""
    conf = Path(__file__).resolve().parents[1] / "src" / "chatemg" / "conf"
    text = (conf / "README.md").read_text(encoding="utf-8")
    missing = [p.stem for p in sorted((conf / group).glob("*.yaml")) if f"`{p.stem}`" not in text]
    assert not missing, f"conf/README.md names no {group} option {missing}"
