"""The one sampler: the reference semantics, and the cached algorithm equal to the oracle."""

import functools

import pytest
import torch

from chatemg.generators import (
    ChatEMG,
    cache_bytes_per_sample,
    preset,
    rotate_channels,
    sample,
    sample_next,
)
from chatemg.generators.decoding import engines, static_decoder
from chatemg.generators.decoding.draws import CategoricalDraw, Draw

from builders import peaked

P, LENGTH = 12, 40  # a short prompt and completion, so the naive oracle runs in milliseconds


pytestmark = pytest.mark.usefixtures("one_torch_thread_per_module")


@pytest.fixture(params=["off", "static"], ids=["eager step", "static step"])
def compile_mode(request, monkeypatch) -> str:
    """The cache's two decoding steps: the eager one (``compile="off"``) and the static-shape
    one, run as ``compile="inductor"`` runs it but with the compiler left out, so no test here
    waits for a compile (tests/test_compiled_decoder.py compiles)."""
    if request.param == "off":
        return "off"
    monkeypatch.setattr(engines, "compiled_step", lambda: static_decoder.static_step)
    return "inductor"


def seeded(seed: int = 1) -> torch.Generator:
    return torch.Generator().manual_seed(seed)


CHATEMG = CategoricalDraw()  # ChatEMG's default draw: temperature 0.8, top 200
GREEDY = CategoricalDraw(top_k=1)


@pytest.fixture(params=["linear", "mlp3"])
def model(request) -> ChatEMG:
    return peaked(ChatEMG(preset("chatemg_tiny", head=request.param)))


#: Both heads, a step prior (whose logits depend on each row's current value) and a momentum
#: prior (on its previous value too): what the cached decoder must reproduce.
DECODED = {
    "linear": {"head": "linear"},
    "mlp3": {"head": "mlp3"},
    "step prior": {"head": "linear", "step_prior": True},
    "momentum prior": {"head": "linear", "step_prior": True, "momentum_reach": 3},
}


def decoded_model(case: str) -> ChatEMG:
    """The network of a :data:`DECODED` case. The priors are shaped like a real one, peaked at
    small changes, with each row of the momentum prior peaked at a different change (a
    near-flat prior makes near-tie draws, which float rounding decides either way)."""
    model = peaked(ChatEMG(preset("chatemg_tiny", **DECODED[case])))
    if model.config.step_prior:
        rows, width = model.step_logits.shape
        change = torch.arange(width) - width // 2
        peak = torch.arange(rows)[:, None] - rows // 2  # the previous change, for momentum rows
        with torch.no_grad():
            model.step_logits.copy_(-(change - peak).abs() / 2.0)
    return model


@pytest.fixture(params=list(DECODED))
def case(request) -> str:
    return request.param


def the_prompts() -> torch.Tensor:
    return torch.randint(0, 1000, (3, P, 8), generator=seeded(7))


@pytest.fixture
def prompts() -> torch.Tensor:
    return the_prompts()


@functools.cache
def oracle(case: str, n_per_prompt: int) -> tuple[torch.Tensor, torch.Tensor]:
    """The naive algorithm's completions and logits for a case on :func:`the_prompts`: the
    reference both decoding steps (eager, static) are held to, the same draw for either, so
    computed once for the pair (it is most of these tests' time). Read, never written."""
    return sample(
        decoded_model(case), the_prompts(), LENGTH, CHATEMG, cached=False, generator=seeded(),
        n_per_prompt=n_per_prompt, return_outputs=True,
    )  # fmt: skip


def test_cached_logits_match_the_oracle_at_every_step_and_samples_are_identical(
    case, prompts, compile_mode
):
    naive, naive_logits = oracle(case, 1)
    cached, cached_logits = sample(
        decoded_model(case), prompts, LENGTH, CHATEMG, generator=seeded(), return_outputs=True,
        compile=compile_mode,
    )  # fmt: skip
    assert naive_logits.shape == cached_logits.shape == (3, LENGTH - P, 8, 1000)
    assert naive_logits.std(dim=-1).amin() > 1.0  # peaked logits: a wrong cache would show
    per_step = (naive_logits - cached_logits).abs().amax(dim=(0, 2, 3))
    assert per_step.amax() <= 1e-4, per_step
    assert torch.equal(naive, cached)


def test_teacher_forcing_reads_the_forced_tokens_and_still_draws(model, prompts):
    def naive(forced):
        return sample(
            model, prompts, LENGTH, CHATEMG, cached=False, generator=seeded(),
            return_outputs=True, forced=forced,
        )  # fmt: skip

    free, free_logits = naive(forced=None)
    same, same_logits = naive(forced=free)
    assert torch.equal(same, free) and torch.equal(same_logits, free_logits)  # its own history
    other = free.clone()
    other[:, P:] = torch.randint(0, 1000, other[:, P:].shape, generator=seeded(3))
    _, forced_logits = naive(forced=other)
    assert torch.equal(forced_logits[:, 0], free_logits[:, 0])  # step P reads only the prompt
    assert not torch.allclose(forced_logits[:, 1:], free_logits[:, 1:])  # later ones: other
    with pytest.raises(ValueError, match="forced tokens must have shape"):
        naive(forced=other[:, :-1])
    with pytest.raises(ValueError, match="cached=False"):  # the cache cannot be forced
        sample(model, prompts, LENGTH, CHATEMG, generator=seeded(), forced=other)


@pytest.mark.parametrize("cached", [False, True])
def test_channel_c_is_predicted_by_the_rotation_that_puts_c_first(model, prompts, cached):
    out, logits = sample(
        model, prompts, LENGTH, CHATEMG, cached=cached, generator=seeded(), return_outputs=True
    )
    for s in (0, 9, LENGTH - P - 1):
        seq = out[:, : P + s]
        for c in range(8):
            expected = model(rotate_channels(seq, c))[0][:, -1]  # the full forward pass
            torch.testing.assert_close(logits[:, s, c], expected, rtol=0, atol=1e-4)
        assert (logits[:, s, 0] - logits[:, s, 1]).abs().amax() > 1.0  # rotations do differ


class NextOfChannel(ChatEMG):
    """Stub: certain that the next value of channel 0 is ``x[-1, source] + 1``."""

    def __init__(self, source: int) -> None:
        super().__init__(preset("chatemg_tiny"))
        self.source = source

    def next_logits(self, idx: torch.Tensor) -> torch.Tensor:
        nxt = (idx[:, -1, self.source] + 1) % self.config.vocab_size
        return torch.nn.functional.one_hot(nxt, self.config.vocab_size).float() * 50.0


def test_the_naive_rotation_order_is_the_reference_roll():
    prompts = (100 * torch.arange(8)).expand(2, 4, 8)  # channel c holds 100 c
    out = sample(NextOfChannel(source=0), prompts, 7, GREEDY, cached=False)
    assert out[0, 4:].tolist() == [[100 * c + k for c in range(8)] for k in (1, 2, 3)]
    # rotation c reads channel (j + c) % 8 at position j, as the reference's roll(-c)
    out = sample(NextOfChannel(source=1), prompts, 5, GREEDY, cached=False)
    assert out[0, 4].tolist() == [100 * ((c + 1) % 8) + 1 for c in range(8)]


@pytest.mark.parametrize("cached", [False, True])
def test_prompts_are_kept_and_values_stay_in_the_vocabulary(model, prompts, cached):
    out = sample(model, prompts, LENGTH, CHATEMG, cached=cached, generator=seeded(), n_per_prompt=2)
    assert out.shape == (6, LENGTH, 8) and out.dtype == torch.long
    assert torch.equal(out[:, :P], prompts.repeat_interleave(2, dim=0))
    assert out.min() >= 0 and out.max() < 1000


@pytest.mark.parametrize("cached", [False, True])
def test_the_generator_alone_decides_the_samples(model, prompts, cached):
    def run(seed):
        return sample(model, prompts, LENGTH, CHATEMG, cached=cached, generator=seeded(seed))

    first = run(1)
    assert torch.equal(first, run(1)) and not torch.equal(first, run(2))


@pytest.mark.parametrize(
    "limits",
    [{"max_batch": 1}, {"max_batch": 2}, {"max_batch": 4}, {"max_batch": 7}, "bytes"],
)
def test_chunked_sampling_equals_unchunked(model, prompts, limits, compile_mode):
    if limits == "bytes":
        limits = {"max_cache_bytes": 2 * cache_bytes_per_sample(model.config, LENGTH)}

    def run(**chunking):
        return sample(
            model, prompts, LENGTH, CHATEMG, generator=seeded(), n_per_prompt=3,
            return_outputs=True, compile=compile_mode, **chunking,
        )  # fmt: skip

    whole, whole_logits = run()
    parts, parts_logits = run(**limits)
    assert torch.equal(whole, parts)
    torch.testing.assert_close(whole_logits, parts_logits, rtol=0, atol=1e-5)


def test_completions_of_one_prompt_equal_repeated_prompts_and_the_oracle(
    case, prompts, compile_mode
):
    model = decoded_model(case)

    def cached(prompts, n_per_prompt):
        return sample(
            model, prompts, LENGTH, CHATEMG, generator=seeded(), n_per_prompt=n_per_prompt,
            compile=compile_mode,
        )  # fmt: skip

    shared = cached(prompts, 4)
    repeated = cached(prompts.repeat_interleave(4, 0), 1)
    naive, _ = oracle(case, 4)
    assert torch.equal(shared, repeated) and torch.equal(shared, naive)
    assert not torch.equal(shared[0], shared[1])  # completions of one prompt differ


def test_sampling_turns_dropout_off_and_restores_training_mode(prompts):
    model = peaked(ChatEMG(preset("chatemg_tiny", dropout=0.5))).train()
    naive = sample(model, prompts, LENGTH, CHATEMG, cached=False, generator=seeded())
    cached = sample(model, prompts, LENGTH, CHATEMG, generator=seeded())
    assert torch.equal(naive, cached) and model.training


def test_top_k_1_is_greedy(model, prompts):
    out, logits = sample(model, prompts, LENGTH, GREEDY, return_outputs=True)
    assert torch.equal(out[:, P:], logits.argmax(dim=-1))


def test_sample_next_draws_the_tempered_top_k_distribution():
    logits = torch.randn(1, 1000, generator=seeded(3)) * 3
    n = 20000
    uniforms = (torch.arange(n) + 0.5) / n  # an even grid: counts follow the CDF exactly
    tokens = sample_next(logits.expand(n, -1), uniforms, temperature=0.5, top_k=20)
    top = torch.topk(logits[0], 20).indices
    assert set(tokens.tolist()) <= set(top.tolist())
    expected = torch.zeros(1000)
    expected[top] = torch.softmax(logits[0, top] / 0.5, dim=0)
    freq = torch.bincount(tokens, minlength=1000) / n
    assert (freq - expected).abs().max() <= 2 / n


def test_masked_logits_and_a_top_k_past_the_finite_ones_draw_only_the_finite():
    logits = torch.full((64, 1000), float("-inf"))
    logits[:, [3, 500, 997]] = torch.tensor([1.0, 2.0, 0.5])
    tokens = sample_next(logits, torch.rand(64, generator=seeded(4)), top_k=200)
    assert set(tokens.tolist()) <= {3, 500, 997}


@pytest.mark.parametrize("cached", [False, True])
def test_bad_arguments_are_refused(model, prompts, cached):
    def run(prompts, length, **kwargs):
        return sample(model, prompts, length, CHATEMG, cached=cached, **kwargs)

    with pytest.raises(ValueError, match="prompt length"):
        run(prompts, P)
    with pytest.raises(ValueError, match="block_size"):
        run(prompts, 65)
    with pytest.raises(ValueError, match="prompts must be"):
        run(prompts[..., :7], LENGTH)
    with pytest.raises(ValueError, match=r"tokens in 0\.\.999"):
        run(prompts + 500, LENGTH)
    with pytest.raises(ValueError, match="n_per_prompt"):
        run(prompts, LENGTH, n_per_prompt=0)
    with pytest.raises(ValueError, match="temperature"):
        CategoricalDraw(temperature=0.0)


class Greedy(Draw):
    """A plugged-in draw that ignores its noise: the most likely token."""

    def random(self, shape, generator, device):
        return torch.zeros(shape, device=device)

    def __call__(self, outputs, noise):
        return outputs.argmax(dim=-1)


def test_the_per_step_draw_is_pluggable(model, prompts):
    naive = sample(model, prompts, LENGTH, Greedy(), cached=False)
    cached, logits = sample(model, prompts, LENGTH, Greedy(), return_outputs=True)
    assert torch.equal(naive, cached) and torch.equal(cached[:, P:], logits.argmax(dim=-1))


def test_a_generator_completes_a_window_n_times_as_it_completes_n_copies(model):
    import numpy as np

    from chatemg.generators.chatemg import ChatEMGGenerator

    generator = ChatEMGGenerator(model=model.config)
    generator.network = model
    windows = np.random.default_rng(0).integers(0, 1000, (2, LENGTH, 8))
    grouped = generator.complete_grouped(windows, P, seed=3, n_per_window=3)
    repeated = generator.complete(np.repeat(windows, 3, axis=0), P, seed=3)
    np.testing.assert_array_equal(grouped, repeated)
    assert not np.array_equal(grouped[0], grouped[1])
