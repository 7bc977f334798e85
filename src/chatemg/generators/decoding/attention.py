"""Attention over two sets of keys, each attended on its own and merged into one softmax.

A decoding step attends to a prompt's keys, shared by every completion of that prompt, and to
each completion's own generated keys. Attending to them separately lets the prompt's keys be
read once for all completions (one ``(m, hs) x (hs, P)`` product per head) while each
completion reads only its own; the two results merge into exactly the attention over the
union, given each part's log-sum-exp of scores (:func:`merge`).

On CPU :func:`attend` is PyTorch's fused flash-attention kernel, which also returns the
log-sum-exp: scores stay in per-thread blocks instead of going out to memory and back, and its
per-head loop costs less than batched matmuls' per-matrix dispatch at a decoding step's sizes
(many rows of few short heads) on the decoder's two threads, not on one (benchmarks/kernels.md).
Elsewhere it is the same arithmetic in plain ops.
"""

from __future__ import annotations

import torch

_flash_cpu = torch.ops.aten._scaled_dot_product_flash_attention_for_cpu


def attend(q: torch.Tensor, k: torch.Tensor, v: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """``softmax(q k^T) v`` (N, nh, Lq, hs) and the scores' log-sum-exp (N, nh, Lq), for
    ``q`` (N, nh, Lq, hs) and ``k``, ``v`` (N, nh, Lk, hs); the scores are not scaled (the
    decoder folds ``1 / sqrt(hs)`` into the query projection).

    The fused kernel trusts its shapes (a mismatch can crash the process), so they are
    checked here.
    """
    n, nh, _, hs = q.shape
    if k.shape != v.shape or k.shape[:2] != (n, nh) or k.size(-1) != hs or k.size(2) < 1:
        raise ValueError(f"attend: q {tuple(q.shape)}, k {tuple(k.shape)}, v {tuple(v.shape)}")
    if q.device.type == "cpu":
        return _flash_cpu(q, k, v, 0.0, False, scale=1.0)
    return attend_portable(q, k, v)


def attend_portable(
    q: torch.Tensor, k: torch.Tensor, v: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """:func:`attend` in plain ops, for any device: the scores are materialised."""
    scores = torch.matmul(q, k.mT)
    lse = scores.logsumexp(dim=-1)
    return torch.matmul(scores.sub_(lse[..., None]).exp_(), v), lse


def merge(
    y_a: torch.Tensor, lse_a: torch.Tensor, y_b: torch.Tensor, lse_b: torch.Tensor
) -> torch.Tensor:
    """Attention over the union of two key sets from each set's result ``y`` (..., hs) and
    log-sum-exp (...): their average weighted by each set's share of the softmax mass,
    ``exp(lse_a) / (exp(lse_a) + exp(lse_b)) = sigmoid(lse_a - lse_b)``."""
    return torch.lerp(y_b, y_a, torch.sigmoid(lse_a - lse_b)[..., None])
