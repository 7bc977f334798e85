"""The decoder's kernels: split attention merged exactly, the fused kernel against plain ops,
the in-place GELU, the row-parallel k-th largest; and the decoder's hand-written pass against
the model's own forward, on every variant of the network."""

import multiprocessing
from collections.abc import Callable

import numpy as np
import pytest
import torch
from torch import nn
from torch.nn import functional as F

from chatemg.generators import ChatEMG, preset, rotate_channels
from chatemg.generators.decoding import engines, static_decoder
from chatemg.generators.decoding.attention import attend, attend_portable, merge
from chatemg.generators.decoding.decoder import RotationDecoder, _gelu_tanh_
from chatemg.generators.decoding.sampling import Draw, _row_pool, kth_largest, sample
from chatemg.generators.networks.model import TwoBranchBackbone
from chatemg.generators.variational import VariationalEMG, variational_preset


def reference(q: torch.Tensor, k: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    return torch.softmax(q @ k.mT, dim=-1) @ v


def qkv(n: int, nh: int, lq: int, lk: int, hs: int, seed: int) -> list[torch.Tensor]:
    gen = torch.Generator().manual_seed(seed)
    return [torch.randn(n, nh, length, hs, generator=gen) * 2 for length in (lq, lk, lk)]


def test_attention_over_two_key_sets_merges_into_attention_over_their_union():
    q, k_a, v_a = qkv(3, 2, 5, 7, 4, seed=0)
    _, k_b, v_b = qkv(3, 2, 5, 4, 4, seed=1)
    y_a, lse_a = attend(q, k_a, v_a)
    y_b, lse_b = attend(q, k_b, v_b)
    joint = reference(q, torch.cat([k_a, k_b], dim=2), torch.cat([v_a, v_b], dim=2))
    torch.testing.assert_close(merge(y_a, lse_a, y_b, lse_b), joint, atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(lse_a, (q @ k_a.mT).logsumexp(dim=-1), atol=1e-5, rtol=1e-5)


def test_the_fused_cpu_kernel_equals_the_portable_path_on_strided_views():
    q, k, v = qkv(4, 2, 1, 9, 8, seed=2)
    keys = torch.zeros(4, 2, 12, 8)  # a cache with room for 12 positions, 9 of them used
    keys[:, :, :9] = k
    fused = attend(q, keys[:, :, :9], v)
    portable = attend_portable(q, keys[:, :, :9], v)
    for a, b in zip(fused, portable, strict=True):
        torch.testing.assert_close(a, b, atol=1e-5, rtol=1e-5)


def test_mismatched_shapes_are_an_error_not_a_crash():
    q, k, v = qkv(2, 2, 1, 5, 4, seed=3)
    with pytest.raises(ValueError, match="attend"):
        attend(q, k[:, :1], v[:, :1])
    with pytest.raises(ValueError, match="attend"):
        attend(q, k[..., :2], v[..., :2])


def test_the_in_place_gelu_is_the_tanh_approximation():
    x = torch.linspace(-40, 40, 20001)
    torch.testing.assert_close(_gelu_tanh_(x.clone()), F.gelu(x, approximate="tanh"))


def test_kth_largest_is_the_same_split_over_threads_or_not():
    x = torch.randn(301, 1000, generator=torch.Generator().manual_seed(4))
    expected = torch.from_numpy(np.sort(x.numpy(), axis=-1)[:, -200, None])
    before = torch.get_num_threads()
    try:
        for threads in (1, 2, 3):
            torch.set_num_threads(threads)
            assert torch.equal(kth_largest(x, 200), expected)
    finally:
        torch.set_num_threads(before)


def test_the_decoder_refuses_a_network_it_would_compute_wrong():
    conditioned = ChatEMG(preset("chatemg_tiny", n_intents=3))
    with pytest.raises(ValueError, match="for_intent"):
        RotationDecoder(conditioned)
    RotationDecoder(conditioned.for_intent(1))  # the plain copy is what it takes
    unknown = ChatEMG(preset("chatemg_tiny"))
    unknown.context_branch.h[1].mlp.gelu = nn.SiLU()  # a layer type the decoder does not know
    with pytest.raises(ValueError, match=r"does not reproduce \['SiLU'\]"):
        RotationDecoder(unknown)


def unusual_settings(model: TwoBranchBackbone) -> TwoBranchBackbone:
    """Every setting the decoder reads off the model's modules away from its default: each kind
    of LayerNorm its own large eps (reading one kind's for another shows), the exact GELU."""
    eps = {"ln_1": 0.5, "ln_2": 1.5, "ln_f": 3.0}
    for name, module in model.named_modules():
        if isinstance(module, nn.LayerNorm):
            module.eps = eps[name.rsplit(".", 1)[-1]]
        elif isinstance(module, nn.GELU):
            module.approximate = "none"
    return model


NETWORKS: dict[str, Callable[[], TwoBranchBackbone]] = {
    "reference": lambda: ChatEMG(preset("chatemg_tiny")),
    "mlp3 head, step prior": lambda: ChatEMG(preset("chatemg_tiny", head="mlp3", step_prior=True)),
    "momentum prior": lambda: ChatEMG(preset("chatemg_tiny", step_prior=True, momentum_reach=4)),
    "no biases": lambda: ChatEMG(preset("chatemg_tiny", head="mlp3", bias=False)),
    "variational": lambda: VariationalEMG(variational_preset("chatemg_tiny", head="mlp3")),
    "unusual settings": lambda: unusual_settings(ChatEMG(preset("chatemg_tiny", head="mlp3"))),
}


class RandomTokens(Draw):
    """Tokens whatever the outputs say: sequences that reach every value, for any readout."""

    def random(self, shape, generator, device):
        return torch.randint(0, 1000, shape, generator=generator, device=device)

    def __call__(self, outputs, noise):
        return noise


@pytest.mark.parametrize("network", NETWORKS)
def test_the_decoders_pass_is_the_models_own_forward(network, monkeypatch):
    """The one check that keeps the decoder's hand-written pass and ``model.py`` in step: a
    layer type the decoder does not know is refused, and any change to a block, a norm, an
    activation, a bias or the head that one side makes and the other does not shows here.
    Over both decoding steps: the eager one and the static-shape one (as ``compile="inductor"``
    runs it, the compiler left out; tests/test_compiled_decoder.py compiles it)."""
    monkeypatch.setattr(engines, "compiled_step", lambda: static_decoder.static_step)
    torch.manual_seed(0)
    model = NETWORKS[network]().double().eval()
    gen = torch.Generator().manual_seed(0)
    with torch.no_grad():  # every parameter redrawn far from its init: one side skipping it shows
        for p in model.parameters():
            p.copy_(torch.randn(p.shape, generator=gen, dtype=p.dtype) * 0.3 + (p.dim() == 1))
    prompts = torch.randint(0, 1000, (2, 6, 8), generator=gen)  # completed to 14 steps
    draws = gen.get_state()

    def run(step: str) -> tuple[torch.Tensor, torch.Tensor]:
        return sample(  # prefill and cached steps, each prompt's keys shared by 2 completions
            model, prompts, 14, RandomTokens(), generator=gen.set_state(draws), n_per_prompt=2,
            return_outputs=True, compile=step,
        )  # fmt: skip

    runs = {step: run(step) for step in ("off", "inductor")}
    tokens = runs["off"][0]
    assert torch.equal(runs["inductor"][0], tokens)  # the draws ignore the outputs: one sequence
    for c in range(8):  # in float64 the two agree to ~1e-14; a LayerNorm eps moved shows
        expected = model(rotate_channels(tokens[:, :-1], c))[0][:, prompts.size(1) - 1 :]
        for _, outputs in runs.values():
            torch.testing.assert_close(outputs[:, :, c], expected, rtol=0, atol=1e-10)
    assert runs["off"][1].std() > 0.1  # outputs that depend on their inputs


def test_a_child_forked_after_the_row_threads_started_gets_threads_of_its_own():
    # torch may run a forked child on one intra-op thread, so kth_largest itself may not use
    # the pool there; a child that does must not inherit the parent's (threadless) pool
    assert _row_pool(2).submit(abs, -1).result() == 1  # the parent's threads are running
    with multiprocessing.get_context("fork").Pool(1) as pool:
        assert pool.apply_async(_use_the_row_pool).get(timeout=30) == 5


def _use_the_row_pool() -> int:
    return _row_pool(2).submit(abs, -5).result(timeout=10)
