"""The flow-matching generator: its network, loss, integrator and sampler, its training with
the project's Lightning recipe, the store, and its config composed in a sweep."""

import json

import numpy as np
import pytest
import torch
from hydra.utils import instantiate

from chatemg.bench.app import generator_config
from chatemg.config import group_option
from chatemg.generators.flow import (
    FlowConfig,
    FlowEMG,
    FlowGenerator,
    continuation_scale,
    sample_flow,
)
from chatemg.generators.networks.recipe import TrainConfig
from chatemg.generators.networks.training import train_generator
from chatemg.intents import Intent
from chatemg.zoo.reuse import fit_or_load, reuse_key
from chatemg.zoo.store import GeneratorStore

from builders import composed, load_benchmark

L, P = 64, 38  # the smoke experiment's windows and prompts: tiny contexts, quick steps


pytestmark = pytest.mark.usefixtures("one_torch_thread_per_module")


def tiny_config(**overrides) -> FlowConfig:
    settings = dict(block_size=L, prompt_length=P, patch=8, n_layer=2, n_head=2, n_embd=32)
    return FlowConfig(**{**settings, **overrides})


def tiny_train(**overrides) -> TrainConfig:
    settings = dict(
        max_steps=30, batch_size=16, warmup_steps=3, val_every_steps=10, val_batches=4,
        rotations=2, progress_bar=False, lr=3e-3,
    )  # fmt: skip
    return TrainConfig(**{**settings, **overrides})


def wave_chunks(n: int, length: int = 160, seed: int = 0) -> list[np.ndarray]:
    """Smooth chunks with something to learn: each channel a slow sine around its own level,
    plus a little noise."""
    rng = np.random.default_rng(seed)
    t = np.arange(length)[:, None]
    chunks = []
    for _ in range(n):
        level, phase = rng.uniform(100, 800, size=8), rng.uniform(0, 2 * np.pi, size=8)
        wave = level + 60 * np.sin(2 * np.pi * t / 50 + phase) + rng.normal(0, 3, (length, 8))
        chunks.append(np.clip(np.rint(wave), 0, 999).astype(np.int16))
    return chunks


def windows_of(chunks: list[np.ndarray], length: int = L) -> np.ndarray:
    return np.stack([c[:length] for c in chunks])


def lively(seed: int = 0) -> FlowEMG:
    """A tiny network whose weights are all redrawn (the head's zeros too), so that the
    velocity depends on every input: a sampler that mixes rows or steps up shows."""
    torch.manual_seed(seed)
    net = FlowEMG(tiny_config())
    gen = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in net.parameters():
            p.copy_(torch.randn(p.shape, generator=gen) * 0.2 + (p.dim() == 1) * 0.1)
        net.scale.fill_(20.0)
    return net.eval()


@pytest.fixture
def prompts() -> torch.Tensor:
    return torch.from_numpy(windows_of(wave_chunks(3, seed=7))[:, :P].astype(np.int64))


def test_forward_gives_a_velocity_per_continuation_step_and_a_finite_loss():
    net = FlowEMG(tiny_config()).train()
    idx = torch.randint(0, 1000, (2, L, 8))
    velocity, loss = net(idx, torch.randint(0, 1000, (2, L)))  # the targets are not read
    assert velocity.shape == (2, L - P, 8) and loss.shape == () and torch.isfinite(loss)
    assert torch.equal(velocity, torch.zeros_like(velocity))  # zero-initialised head


def test_the_loss_is_the_rectified_flow_mse_with_fixed_draws_in_evaluation():
    net = lively()
    idx = torch.from_numpy(windows_of(wave_chunks(4)).astype(np.int64))
    _, loss = net(idx)
    _, again = net(idx)
    assert torch.equal(loss, again)  # every validation scores the same draws
    memory = net.encode(idx[:, :P])
    x1 = torch.diff(idx[:, P - 1 :].float(), dim=1) / net.scale  # the changes, from the prompt's
    rng = torch.Generator().manual_seed(0)
    t = torch.rand(4, generator=rng)
    x0 = torch.randn(x1.shape, generator=rng)
    xt = (1 - t[:, None, None]) * x0 + t[:, None, None] * x1
    expected = ((net.velocity(xt, t, memory) - (x1 - x0)) ** 2).mean()
    torch.testing.assert_close(loss, expected)
    net.train()
    torch.manual_seed(1)
    first = net(idx)[1]
    torch.manual_seed(2)
    assert not torch.equal(first, net(idx)[1])  # training draws from torch's RNG


def test_the_prompt_memory_never_reads_the_continuation_and_the_velocity_reads_all_of_it():
    net = lively()
    idx = torch.from_numpy(windows_of(wave_chunks(2)).astype(np.int64))
    memory = net.encode(idx[:, :P])
    y = torch.randn(2, L - P, 8, generator=torch.Generator().manual_seed(0))
    t = torch.full((2,), 0.3)
    base = net.velocity(y, t, memory)
    for step in (0, L - P - 1):  # the first and last (padded patch) steps reach every output
        changed = y.clone()
        changed[:, step, 3] += 1.0
        assert (net.velocity(changed, t, memory) - base)[:, :, 0].abs().amin() > 0
    other = idx.clone()
    other[:, 0, 0] = (other[:, 0, 0] + 500) % 1000  # the earliest (front-padded) prompt step
    assert (net.velocity(y, t, net.encode(other[:, :P])) - base).abs().amax() > 1e-4
    assert (net.velocity(y, torch.full((2,), 0.7), memory) - base).abs().amax() > 1e-4


@pytest.mark.parametrize("solver", ["euler", "midpoint"])
def test_the_integrator_is_the_named_fixed_step_solver(solver, monkeypatch):
    """On the field v(y, t) = y the exact flow is e^t; Euler takes (1 + h)^n, midpoint
    (1 + h + h^2 / 2)^n, and on a constant field both are exact."""
    net = lively()
    memory = net.encode(torch.zeros(1, P, 8, dtype=torch.long))
    noise = torch.randn(1, 5, 8, dtype=torch.float64)
    monkeypatch.setattr(net, "velocity", lambda y, t, m: y)
    h = 1 / 4
    factor = (1 + h) ** 4 if solver == "euler" else (1 + h + h * h / 2) ** 4
    torch.testing.assert_close(net.integrate(noise, memory, 4, solver), noise * factor)
    monkeypatch.setattr(net, "velocity", lambda y, t, m: torch.full_like(y, 2.0))
    torch.testing.assert_close(net.integrate(noise, memory, 3, solver), noise + 2.0)


def test_samples_keep_the_prompt_and_are_envelope_integers(prompts):
    net = lively()
    out = sample_flow(net, prompts, L, steps=3, generator=torch.Generator().manual_seed(0),
                      n_per_prompt=2)  # fmt: skip
    assert out.shape == (6, L, 8) and out.dtype == torch.long
    assert torch.equal(out[:, :P], prompts.repeat_interleave(2, dim=0))
    assert out.min() >= 0 and out.max() <= 999
    assert not torch.equal(out[0], out[1])  # two completions of one prompt differ
    net.scale.fill_(5000.0)  # a huge spread: the clip is exercised
    wide = sample_flow(net, prompts, L, steps=2, generator=torch.Generator().manual_seed(0))
    assert wide.min() == 0 and wide.max() == 999


def test_the_seed_alone_decides_the_samples_whatever_the_batching(prompts):
    net = lively()

    def run(seed, **limits):
        generator = torch.Generator().manual_seed(seed)
        return sample_flow(net, prompts, L, steps=3, generator=generator, n_per_prompt=4, **limits)

    first = run(1)
    assert torch.equal(first, run(1)) and not torch.equal(first, run(2))
    for max_batch in (1, 4, 5):
        torch.testing.assert_close(run(1, max_batch=max_batch), first, rtol=0, atol=1)


def test_any_prompt_and_window_length_up_to_the_block_is_completed():
    net = lively()
    for prompt, length in ((1, L), (32, 40), (P, L), (L - 1, L)):
        out = sample_flow(net, torch.full((2, prompt, 8), 300), length, steps=1)
        assert out.shape == (2, length, 8)
    with pytest.raises(ValueError, match="block_size"):
        sample_flow(net, torch.zeros(1, P, 8, dtype=torch.long), L + 1, steps=1)
    with pytest.raises(ValueError, match="solver"):
        sample_flow(net, torch.zeros(1, P, 8, dtype=torch.long), L, steps=1, solver="rk4")


def test_the_scale_is_the_rms_of_the_continuations_changes_or_offsets():
    ramp = np.repeat(np.arange(100)[:, None] * 2, 8, axis=1).astype(np.int16)
    assert continuation_scale([ramp], P, L) == pytest.approx(2.0)  # every change is 2
    # every window's offset k steps after its prompt is 2 (k + 1), k = 0 .. L - P - 1
    expected = np.sqrt(np.mean(np.square(2 * np.arange(1, L - P + 1))))
    assert continuation_scale([ramp], P, L, space="offsets") == pytest.approx(expected)
    for space in ("changes", "offsets"):
        assert continuation_scale([np.full((100, 8), 7)], P, L, space) == 1.0  # at least 1
        assert continuation_scale([ramp[:10]], P, L, space) == 50.0  # no window: the default


@pytest.mark.parametrize("space", ["changes", "offsets"])
def test_the_data_space_maps_back_to_the_same_envelope_values(space):
    net = FlowEMG(tiny_config(space=space))
    net.scale.fill_(7.0)
    values = torch.randint(0, 1000, (3, L - P, 8))
    last = torch.randint(0, 1000, (3, 8)).float()
    assert torch.equal(net.to_values(net.to_flow(values, last), last), values)


@pytest.mark.parametrize("space", ["changes", "offsets"])
def test_the_untrained_model_draws_a_random_walk_or_independent_offsets(space):
    """Velocity 0 (the zero-initialised head) leaves the noise as it is: Gaussian changes of
    the scale's size from the prompt's end (a random walk), or offsets from it."""
    net = FlowEMG(tiny_config(space=space))
    net.scale.fill_(4.0)
    prompts = torch.full((400, P, 8), 500)
    out = sample_flow(net, prompts, L, steps=2, generator=torch.Generator().manual_seed(0))
    relative = out[:, P - 1 :].double() - 500
    drawn = torch.diff(relative, dim=1) if space == "changes" else relative[:, 1:]
    assert drawn.mean().abs() < 0.1 and drawn.std() == pytest.approx(4.0, rel=0.05)
    lag_1 = torch.corrcoef(torch.stack((drawn[:, 1:].flatten(), drawn[:, :-1].flatten())))[0, 1]
    assert lag_1.abs() < 0.05  # independent draws, step after step


def test_bad_settings_are_refused():
    with pytest.raises(ValueError, match="prompt_length"):
        FlowConfig(block_size=64, prompt_length=64)
    with pytest.raises(ValueError, match="n_head"):
        FlowConfig(n_embd=30, n_head=4)
    with pytest.raises(ValueError, match="solver"):
        FlowGenerator(model=tiny_config(), solver="heun")
    with pytest.raises(ValueError, match="space"):
        tiny_config(space="levels")


def test_train_generator_lowers_the_validation_loss():
    torch.manual_seed(0)
    net = FlowEMG(tiny_config())
    net.scale.fill_(continuation_scale(wave_chunks(6), P, L))
    result = train_generator(net, wave_chunks(6), tiny_train(), seed=0)
    assert len(result.val_losses) == 3 and result.val_losses[-1] < result.val_losses[0]
    assert not net.training


@pytest.fixture(scope="module")
def trained() -> FlowGenerator:
    generator = FlowGenerator(model=tiny_config(), train=tiny_train(max_steps=20), steps=2)
    generator.fit(wave_chunks(6), seed=0)
    return generator


def test_generator_trains_completes_from_the_prompt_only_and_round_trips(trained, tmp_path):
    assert trained.result.best_val_loss == pytest.approx(min(trained.result.val_losses))
    assert trained.result.steps == 20
    assert trained.result.val_floor is None  # a cross-entropy floor: not this loss's
    assert float(trained.network.scale) == pytest.approx(continuation_scale(wave_chunks(6), P, L))
    windows = windows_of(wave_chunks(2, seed=5))
    out = trained.complete(windows, P, seed=0)
    assert out.shape == windows.shape and out.dtype == np.int16
    np.testing.assert_array_equal(out[:, :P], windows[:, :P])
    assert out.min() >= 0 and out.max() <= 999
    scrambled = windows.copy()
    scrambled[:, P:] = 0  # what follows the prompt is never read
    np.testing.assert_array_equal(trained.complete(scrambled, P, seed=0), out)
    assert not np.array_equal(trained.complete(windows, P, seed=1), out)
    grouped = trained.complete_grouped(windows, P, seed=0, n_per_window=3)
    np.testing.assert_array_equal(grouped, trained.complete(np.repeat(windows, 3, axis=0), P, 0))

    trained.save(tmp_path)
    reloaded = FlowGenerator(model=tiny_config(), train=tiny_train(max_steps=20), steps=2)
    reloaded.load(tmp_path)
    np.testing.assert_array_equal(reloaded.complete(windows, P, seed=0), out)
    assert reloaded.settings() == trained.settings()
    assert tuple(reloaded.training_result().val_losses) == trained.result.val_losses
    assert trained.sampling_settings() == {"steps": 2, "solver": "midpoint"}
    assert trained.context_length() == L and trained.nll(windows) is None


def test_same_seed_same_weights():
    a, b = (FlowGenerator(tiny_config(), tiny_train(max_steps=3)) for _ in range(2))
    a.fit(wave_chunks(4), seed=3)
    b.fit(wave_chunks(4), seed=3)
    for name, value in a.network.state_dict().items():
        assert torch.equal(value, b.network.state_dict()[name]), name
    with pytest.raises(RuntimeError, match=r"FlowGenerator\.generate\(\) before fit"):
        FlowGenerator().complete(np.zeros((1, 256, 8)), 150, seed=0)


def test_the_store_trains_it_once_and_the_reloaded_model_draws_the_same_windows(tmp_path):
    store, chunks = GeneratorStore(tmp_path), wave_chunks(4)

    def make() -> FlowGenerator:
        return FlowGenerator(model=tiny_config(), train=tiny_train(max_steps=4), steps=2)

    first, second = make(), make()
    assert fit_or_load(first, chunks, Intent.OPEN, 0, store) is False
    assert fit_or_load(second, chunks, Intent.OPEN, 0, store) is True  # loaded, not trained
    windows = windows_of(wave_chunks(2, seed=9))
    np.testing.assert_array_equal(second.complete(windows, P, 4), first.complete(windows, P, 4))
    changed = FlowGenerator(model=tiny_config(n_embd=16), train=tiny_train(max_steps=4))
    assert reuse_key(changed, chunks, Intent.OPEN, 0) != reuse_key(first, chunks, Intent.OPEN, 0)
    # the sampler's settings are not the model's: the same weights serve every step count
    fewer = FlowGenerator(model=tiny_config(), train=tiny_train(max_steps=4), steps=1)
    assert reuse_key(fewer, chunks, Intent.OPEN, 0) == reuse_key(first, chunks, Intent.OPEN, 0)


def test_a_snapshot_is_the_runs_raw_weights_at_its_step(tmp_path):
    train = tiny_train(max_steps=6, snapshot_steps=(0, 3))
    run = FlowGenerator(model=tiny_config(), train=train)
    run.fit(wave_chunks(4), seed=0)
    assert set(run.snapshots) == {0, 3}
    at_3 = FlowGenerator(model=tiny_config(), train=train, snapshot=3)
    at_3.fit(wave_chunks(4), seed=0)
    for name, value in at_3.network.state_dict().items():
        assert torch.equal(value, run.snapshots[3][name]), name
    run.save(tmp_path)
    loaded = FlowGenerator(model=tiny_config(), train=train, snapshot=0)
    loaded.load(tmp_path)
    assert torch.equal(loaded.network.head.weight, torch.zeros_like(loaded.network.head.weight))
    assert float(loaded.network.scale) == float(run.network.scale)  # set before step 0


def test_the_config_builds_the_documented_generator():
    built = instantiate(group_option("generator", "flow"))
    assert isinstance(built, FlowGenerator)
    assert built.model == FlowConfig(block_size=256, prompt_length=150)
    assert (built.train.max_steps, built.train.batch_size, built.train.lr) == (1200, 32, 1e-3)
    assert (built.steps, built.solver, built.snapshot) == (4, "midpoint", None)
    assert FlowEMG(built.model).num_params() == pytest.approx(1.1e6, rel=0.05)


@pytest.mark.parametrize(
    ("overrides", "window", "prompt", "steps", "batch"),
    [
        (("experiment=public", "+cell=synthetic_flow"), 256, 150, 400, 8),
        (("experiment=smoke", "+cell=synthetic_flow"), 64, 38, 1200, 32),
        (("experiment=scaling", "generator=flow"), 256, 150, 800, 32),
    ],
)
def test_it_composes_in_a_sweep_with_the_jobs_window_prompt_and_budget(
    overrides, window, prompt, steps, batch
):
    cfg = composed(*overrides)
    assert cfg.hydra.runtime.choices.generator == "flow"
    assert cfg.generator.display.label == "Flow matching"
    built = instantiate(generator_config(cfg))
    assert isinstance(built, FlowGenerator)
    assert (built.model.block_size, built.model.prompt_length) == (window, prompt)
    assert (built.train.max_steps, built.train.batch_size) == (steps, batch)
    if "experiment=scaling" in overrides:  # the dose-response's points are this run's steps
        assert built.snapshot == cfg.budget.generator_snapshot
        assert built.train.snapshot_steps == tuple(cfg.budget.generator_train.snapshot_steps)


def test_its_sampling_settings_are_typed_parameters_of_the_registered_model():
    from chatemg.zoo.registry import signature

    params = {p.name: p for p in signature(FlowGenerator()).params}
    assert (params["steps"].dtype.name, params["steps"].default) == ("long", 4)
    assert (params["solver"].dtype.name, params["solver"].default) == ("string", "midpoint")


def test_the_benchmark_trains_times_and_prints_its_json_last(capsys):
    module = load_benchmark("flow_generator")
    tiny = ["model.block_size=64", "model.prompt_length=38", "model.n_layer=1", "model.n_head=2"]
    tiny += ["model.n_embd=16", "train.max_steps=2", "train.val_every_steps=1"]
    tiny += ["train.val_batches=1"]
    argv = ["--intents", "open", "--prompts", "2", "--completions", "2", "--repeats", "1"]
    threads = torch.get_num_threads()
    try:
        module.main([*argv, "--threads", "1", "--set", *tiny])
    finally:
        torch.set_num_threads(threads)  # the benchmark sets it for the whole process
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["benchmark"] == "flow_generator" and summary["simulated"]
    machine = {"cpu", "cores", "load_average", "cpus_usable", "torch_threads"}  # provenance's
    assert machine <= set(summary["machine"])
    assert len(summary["load_average_before"]) == 3
    (open_,) = summary["intents"].values()
    assert open_["steps"] == 2 and open_["sampling"]["windows"] == 4
    assert summary["windows_per_s_min"] == open_["sampling"]["windows_per_s"] > 0
    assert (summary["window_length"], summary["prompt_length"]) == (64, 38)
