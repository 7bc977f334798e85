"""The analytic bytes and FLOPs per generated window, against a count done by hand."""

from dataclasses import replace

import pytest

from chatemg.generators.decoding.cost import (
    Grouping,
    cache_bytes_per_sample,
    roofline_windows_per_s,
    window_bytes,
    window_flops,
)
from chatemg.generators.networks.model import ChatEMGConfig

# One layer, one head, width 2, two channels, three values: every term countable by hand.
# Prompt 2 steps completed to 4: the prefill predicts step 2, one decoding step (the token at
# position 2, attending to keys 0..2) predicts step 3. One prompt, two completions.
TINY = ChatEMGConfig(n_layer=1, n_head=1, n_embd=2, n_channels=2, vocab_size=3, block_size=8)
P, LENGTH = 2, 4


def test_flops_per_window_match_a_hand_count():
    # rows = 2 branches x 2 rotations = 4. Head per rotation: (1x4)(4x2) + (1x2)(2x3) = 14 MACs.
    # Prefill, per row: q,k,v of 2 positions (1x2)(2x6) = 24 MACs; the last position alone:
    # attention over 2 keys 2*2 + 2*2 = 8, c_proj 4, c_fc 16, mlp proj 16 -> 68 MACs = 136 FLOPs.
    prefill = 4 * 136 + 2 * 2 * 14  # = 600, split over 2 completions
    # Decoding step, per row: Linears 12 + 4 + 16 + 16 = 48 MACs, attention over 3 keys
    # 3*2 + 3*2 = 12 MACs -> 120 FLOPs; head 28 FLOPs per rotation.
    decode = 4 * 120 + 2 * 28  # = 536
    assert window_flops(TINY, P, LENGTH, Grouping(1, 2)) == prefill / 2 + decode == 836
    # two heads of width 1 split the same dot products: the same arithmetic as one
    two_heads = replace(TINY, n_head=2)
    assert window_flops(two_heads, P, LENGTH, Grouping(1, 2)) == 836
    # a step prior adds one logit per value (3) per rotation (2) for each of the window's two
    # predicted steps (the prefill's, shared by 2 completions, and its own decoding step's)
    with_prior = replace(TINY, step_prior=True)
    assert window_flops(with_prior, P, LENGTH, Grouping(1, 2)) == 836 + 3 * 2 / 2 + 3 * 2 == 845


def test_bytes_per_window_match_a_hand_count():
    # keys + values of one position: 1 layer x (k, v) x 2 branches x 2 rotations x 2 floats x 4 B
    position = 64
    # the decoding step reads the prompt's 2 positions once for both completions (1 each) and
    # its own 1 generated position, and writes that position
    kv = (2 / 2 + 1) * position + position
    # float32 outputs (prefill's and the step's, 2 rotations x 3 values), written and read
    # once; the attention scores stay in the fused kernel's cache-sized blocks
    activations = 2 * 12 * 4
    # weights read once per step for the chunk of 2 windows: per branch 66 floats (c_attn
    # 12 + 6, c_proj 4 + 2, c_fc 16 + 8, mlp proj 16 + 2), head 8, LM head 6
    weights = (2 * 66 + 8 + 6) * 4 / 2
    prefill = 2 * 2 * position / 2  # its 2 positions written and read once, per completion
    expected = kv + activations + weights + prefill
    assert window_bytes(TINY, P, LENGTH, Grouping(1, 2), chunk_windows=2) == expected == 708
    # decoded one completion at a time, each reads the prompt itself: one position more
    alone = window_bytes(TINY, P, LENGTH, Grouping(1, 2, shared=1), chunk_windows=2)
    assert alone == expected + position
    assert cache_bytes_per_sample(TINY, LENGTH) == 3 * position
    assert window_bytes(TINY, P, LENGTH, Grouping(1, 2), 2, cache_itemsize=2) < expected
    # two heads: more scores, none of them memory traffic
    two_heads = replace(TINY, n_head=2)
    assert window_bytes(two_heads, P, LENGTH, Grouping(1, 2), 2) == expected


def test_the_roofline_is_the_slower_of_moving_bytes_and_doing_arithmetic():
    assert roofline_windows_per_s(100, 10, bandwidth=1000, flop_rate=1000) == 10  # memory
    assert roofline_windows_per_s(10, 100, bandwidth=1000, flop_rate=1000) == 10  # compute
    assert roofline_windows_per_s(10, 10, bandwidth=1000, flop_rate=1000) == 100


def test_bad_groupings_are_refused():
    with pytest.raises(ValueError, match="need >= 1 prompt"):
        Grouping(0, 4)
    with pytest.raises(ValueError, match="shared must lie"):
        Grouping(2, 4, shared=5)
