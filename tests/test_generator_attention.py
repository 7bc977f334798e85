"""The decoder's kernels: split attention merged exactly, the fused kernel against plain ops,
the in-place GELU, and the row-parallel k-th largest."""

import multiprocessing

import numpy as np
import pytest
import torch
from torch.nn import functional as F

from chatemg.generators import ChatEMG, preset
from chatemg.generators.attention import attend, attend_portable, merge
from chatemg.generators.decoder import RotationDecoder, _gelu_tanh_
from chatemg.generators.sampling import _row_pool, kth_largest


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


def test_the_decoder_refuses_an_intent_conditioned_model():
    conditioned = ChatEMG(preset("chatemg_tiny", n_intents=3))
    with pytest.raises(ValueError, match="for_intent"):
        RotationDecoder(conditioned)
    RotationDecoder(conditioned.for_intent(1))  # the plain copy is what it takes


def test_a_child_forked_after_the_row_threads_started_gets_threads_of_its_own():
    # torch may run a forked child on one intra-op thread, so kth_largest itself may not use
    # the pool there; a child that does must not inherit the parent's (threadless) pool
    assert _row_pool(2).submit(abs, -1).result() == 1  # the parent's threads are running
    with multiprocessing.get_context("fork").Pool(1) as pool:
        assert pool.apply_async(_use_the_row_pool).get(timeout=30) == 5


def _use_the_row_pool() -> int:
    return _row_pool(2).submit(abs, -5).result(timeout=10)
