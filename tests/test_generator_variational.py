"""The variational regression generator: loss, KL weight, untied head, causality, the cached
sampler against its recompute-everything oracle, and training behind the generator interface."""

import numpy as np
import pytest
import torch

from chatemg.generators.decoding.sampling import sample
from chatemg.generators.networks.recipe import TrainConfig
from chatemg.generators.networks.training import train_generator
from chatemg.generators.variational import (
    GaussianDraw,
    VariationalEMG,
    VariationalGenerator,
    to_tokens,
    to_unit,
    variational_preset,
)

from builders import peaked

P, LENGTH = 12, 40  # a short prompt and completion, so the naive oracle runs in milliseconds


pytestmark = pytest.mark.usefixtures("one_torch_thread_per_module")


def sawtooth_chunks(n: int, length: int = 120, seed: int = 0) -> list[np.ndarray]:
    """Predictable chunks: each channel counts up from its own offset."""
    rng = np.random.default_rng(seed)
    t = np.arange(length)[:, None]
    return [((t * 7 + rng.integers(0, 999, size=8)) % 1000).astype(np.int16) for _ in range(n)]


def seeded(seed: int = 1) -> torch.Generator:
    return torch.Generator().manual_seed(seed)


def tiny(**overrides) -> VariationalEMG:
    torch.manual_seed(0)
    return VariationalEMG(variational_preset("chatemg_tiny", **overrides))


def sharp(model: VariationalEMG, seed: int = 0) -> VariationalEMG:
    """Redraw every weight so outputs depend strongly on inputs (:func:`~builders.peaked`),
    then scale the Gaussian head so the means spread inside the range and sigma is ~0.1 (~50
    values): peaked but not flat."""
    peaked(model, seed)
    with torch.no_grad():
        model.gauss_head.weight.mul_(torch.tensor([[0.2], [0.1]]))
        model.gauss_head.bias.copy_(torch.tensor([0.0, -5.0]))
    return model.eval()


@pytest.fixture(params=["linear", "mlp3"])
def model(request) -> VariationalEMG:
    return sharp(tiny(head=request.param))


@pytest.fixture
def prompts() -> torch.Tensor:
    return torch.randint(0, 1000, (3, P, 8), generator=seeded(7))


def test_forward_gives_mean_and_log_variance_at_every_step_and_a_finite_loss(model):
    idx = torch.randint(0, 1000, (2, 10, 8))
    output, loss = model(idx)
    assert output.shape == (2, 10, 2) and loss is None
    output, loss = model(idx, torch.randint(0, 1000, (2, 10)))
    assert loss.shape == () and torch.isfinite(loss)
    torch.testing.assert_close(model.next_params(idx), output[:, -1])


def test_loss_terms_are_the_reparameterised_mse_and_the_kl_to_the_prior(model):
    output = torch.randn(2, 10, 2)
    targets = torch.randint(0, 1000, (2, 10))
    eps = torch.randn(2, 10)
    reconstruction, kl = model.loss_terms(output, targets, eps)
    mu, logvar = output[..., 0], output[..., 1]
    z = mu + torch.exp(logvar / 2) * eps
    torch.testing.assert_close(reconstruction, ((z - (targets / 999 * 2 - 1)) ** 2).mean())
    normal = torch.distributions.Normal
    expected_kl = torch.distributions.kl_divergence(normal(mu, (logvar / 2).exp()), normal(0, 1))
    torch.testing.assert_close(kl, expected_kl.mean())


@pytest.mark.parametrize("kl_weight", [0.0, 0.5, 3.0])
def test_the_loss_is_reconstruction_plus_kl_weight_times_kl(kl_weight):
    net = tiny(kl_weight=kl_weight)
    idx, targets = torch.randint(0, 1000, (2, 10, 8)), torch.randint(0, 1000, (2, 10))
    torch.manual_seed(3)
    output, loss = net(idx, targets)
    torch.manual_seed(3)  # the same reparameterisation noise
    reconstruction, kl = net.loss_terms(output, targets)
    if kl_weight == 0:
        assert torch.equal(loss, reconstruction)
    torch.testing.assert_close(loss, reconstruction + kl_weight * kl)
    assert kl > 0  # init: sigma ~ 1 but mu, logvar not exactly the prior's


@pytest.mark.parametrize("kl_weight", [1e-3, 1.0, 100.0])
def test_small_kl_weight_drives_sigma_to_zero_and_a_large_one_to_the_prior(kl_weight):
    """Minimise the loss over a free (mu, logvar) for one target: the optimum is
    sigma^2 = w / (w + 2), mu = 2 y / (2 + w) (the module doc), whatever the target."""
    net = tiny(kl_weight=kl_weight)
    eps = torch.randn(1, 4096, generator=seeded(0))
    eps = (eps - eps.mean()) / eps.std(correction=0)  # sample moments exactly 0 and 1
    targets = torch.full((1, 4096), 800)
    params = torch.zeros(2, requires_grad=True)
    optimiser = torch.optim.LBFGS([params], max_iter=200, line_search_fn="strong_wolfe")

    def closure():
        optimiser.zero_grad()
        reconstruction, kl = net.loss_terms(params.expand(1, 4096, 2), targets, eps)
        loss = reconstruction + kl_weight * kl
        loss.backward()
        return loss

    optimiser.step(closure)
    mu, sigma2 = params[0].item(), params[1].exp().item()
    y = 800 / 999 * 2 - 1
    assert sigma2 == pytest.approx(kl_weight / (kl_weight + 2), rel=1e-3)
    assert mu == pytest.approx(2 * y / (2 + kl_weight), rel=1e-3)


def test_the_head_is_not_tied_to_the_token_embedding(model):
    assert not hasattr(model, "lm_head")
    assert model.gauss_head.weight.shape == (2, model.config.n_embd)
    assert model.wte.weight.shape == (1000, model.config.n_embd)
    named = list(model.named_parameters(remove_duplicate=False))
    assert len({id(p) for _, p in named}) == len(named)  # no parameter shared
    assert model.num_params() == sum(p.numel() for _, p in named)


@pytest.mark.parametrize("channel", [0, 3, 7])
def test_a_future_change_in_any_channel_never_reaches_earlier_outputs(model, channel):
    idx = torch.randint(0, 1000, (2, 12, 8))
    changed = idx.clone()
    changed[:, 6, channel] = (changed[:, 6, channel] + 500) % 1000
    before, after = model(idx)[0], model(changed)[0]
    torch.testing.assert_close(before[:, :6], after[:, :6], rtol=0, atol=1e-6)
    assert (before[:, 6:] - after[:, 6:]).abs().amax() > 1e-3  # the change does reach step 6


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_cached_params_match_the_oracle_at_every_step_and_samples_are_identical(
    model, prompts, dtype
):
    model = model.to(dtype)
    naive, naive_params = sample(
        model, prompts, LENGTH, GaussianDraw(), cached=False, generator=seeded(),
        return_outputs=True,
    )  # fmt: skip
    cached, cached_params = sample(
        model, prompts, LENGTH, GaussianDraw(), generator=seeded(), return_outputs=True
    )
    assert naive_params.shape == cached_params.shape == (3, LENGTH - P, 8, 2)
    assert naive_params.dtype == cached_params.dtype == dtype
    per_step = (naive_params - cached_params).abs().amax(dim=(0, 2, 3))
    assert per_step.amax() <= 1e-4, per_step
    assert torch.equal(naive, cached)
    # the outputs do depend on the rotation and the step: a wrong cache would show
    assert (naive_params[:, :, 0] - naive_params[:, :, 1]).abs().amax() > 0.05
    assert naive_params[..., 0].std(dim=1).amin() > 0.01


def test_samples_are_draws_from_the_predicted_gaussians(model, prompts):
    out, params = sample(
        model, prompts, LENGTH, GaussianDraw(), generator=seeded(), return_outputs=True
    )
    mu, sigma = params[..., 0], params[..., 1].mul(0.5).exp()
    z = (to_unit(out[:, P:], 999) - mu) / sigma  # standardised draws, up to rounding
    assert z.mean().abs() < 0.15 and 0.85 < z.std() < 1.15
    greedy, greedy_params = sample(
        model, prompts, LENGTH, GaussianDraw(temperature=0.0), return_outputs=True
    )
    assert torch.equal(greedy[:, P:], to_tokens(greedy_params[..., 0], 999))


@pytest.mark.parametrize("cached", [False, True])
def test_prompts_are_kept_and_values_are_integers_in_range(model, prompts, cached):
    wide = GaussianDraw(temperature=50.0)
    out = sample(model, prompts, LENGTH, wide, cached=cached, generator=seeded(), n_per_prompt=2)
    assert out.shape == (6, LENGTH, 8) and out.dtype == torch.long
    assert torch.equal(out[:, :P], prompts.repeat_interleave(2, dim=0))
    assert out.min() == 0 and out.max() == 999  # a wide spread: the clip is exercised


@pytest.mark.parametrize("cached", [False, True])
def test_the_generator_alone_decides_the_samples(model, prompts, cached):
    def run(seed):
        return sample(model, prompts, LENGTH, GaussianDraw(), cached=cached, generator=seeded(seed))

    first = run(1)
    assert torch.equal(first, run(1)) and not torch.equal(first, run(2))


def test_chunked_and_shared_prompt_sampling_equal_the_oracle(model, prompts):
    naive = sample(
        model, prompts, LENGTH, GaussianDraw(), cached=False, generator=seeded(), n_per_prompt=3
    )
    for limits in ({}, {"max_batch": 2}, {"max_batch": 4}):
        cached = sample(
            model, prompts, LENGTH, GaussianDraw(), generator=seeded(), n_per_prompt=3, **limits
        )
        assert torch.equal(naive, cached), limits
    assert not torch.equal(naive[0], naive[1])  # completions of one prompt differ


def test_to_tokens_rounds_and_clips_and_inverts_to_unit():
    tokens = torch.arange(1000)
    assert torch.equal(to_tokens(to_unit(tokens, 999), 999), tokens)
    assert to_tokens(torch.tensor([-3.0, 3.0]), 999).tolist() == [0, 999]
    draw = GaussianDraw()
    assert draw(torch.tensor([[-1.0, 0.0], [0.0, -60.0]]), torch.tensor([-0.5, 1.0])).tolist() == [
        0,
        500,  # (0 + 1) / 2 * 999 = 499.5 rounds to even
    ]


def test_bad_settings_are_refused(model, prompts):
    with pytest.raises(ValueError, match="kl_weight"):
        variational_preset("chatemg_tiny", kl_weight=-1.0)
    with pytest.raises(ValueError, match="temperature"):
        GaussianDraw(temperature=-1.0)
    with pytest.raises(ValueError, match="prompt length"):
        sample(model, prompts, P, GaussianDraw())
    with pytest.raises(ValueError, match="block_size"):
        sample(model, prompts, 65, GaussianDraw(), cached=False)


def tiny_train(**overrides) -> TrainConfig:
    settings = dict(
        max_steps=60,
        batch_size=16,
        warmup_steps=5,
        val_every_steps=20,
        val_batches=4,
        rotations=2,
        progress_bar=False,
        lr=3e-3,
    )
    return TrainConfig(**{**settings, **overrides})


def test_train_generator_lowers_the_validation_loss():
    torch.manual_seed(0)
    net = VariationalEMG(variational_preset("chatemg_tiny"))
    result = train_generator(net, sawtooth_chunks(6), tiny_train(), seed=0)
    assert len(result.val_losses) == 3 and result.val_losses[-1] < result.val_losses[0]
    assert not net.training


def test_generator_trains_completes_from_the_prompt_only_and_round_trips(tmp_path):
    generator = VariationalGenerator(model=variational_preset("chatemg_tiny"), train=tiny_train())
    generator.fit(sawtooth_chunks(6), seed=0)
    assert generator.result.best_val_loss == pytest.approx(min(generator.result.val_losses))
    windows = np.stack([c[:64] for c in sawtooth_chunks(2, seed=5)])
    out = generator.complete(windows, prompt_length=40, seed=0)
    assert out.shape == windows.shape and out.dtype == np.int16
    np.testing.assert_array_equal(out[:, :40], windows[:, :40])
    assert out.min() >= 0 and out.max() <= 999
    scrambled = windows.copy()
    scrambled[:, 40:] = 0  # what follows the prompt is never read
    np.testing.assert_array_equal(generator.complete(scrambled, 40, seed=0), out)
    assert not np.array_equal(generator.complete(windows, 40, seed=1), out)

    generator.save(tmp_path)
    reloaded = VariationalGenerator(model=variational_preset("chatemg_tiny"), train=tiny_train())
    reloaded.load(tmp_path)
    np.testing.assert_array_equal(reloaded.complete(windows, 40, seed=0), out)
    assert reloaded.settings() == generator.settings()
    assert generator.settings()["model"]["kl_weight"] == 0.01


def test_same_seed_same_weights():
    a, b = (
        VariationalGenerator(variational_preset("chatemg_tiny"), tiny_train(max_steps=5))
        for _ in range(2)
    )
    a.fit(sawtooth_chunks(4), seed=3)
    b.fit(sawtooth_chunks(4), seed=3)
    for pa, pb in zip(a.network.parameters(), b.network.parameters(), strict=True):
        assert torch.equal(pa, pb)
    with pytest.raises(RuntimeError, match=r"VariationalGenerator\.generate\(\) before fit"):
        VariationalGenerator().complete(np.zeros((1, 64, 8)), 40, seed=0)
