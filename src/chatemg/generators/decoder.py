"""Inference-only two-branch network with a key-value cache over the channel rotations.

Generation needs, for every new step, the model's prediction for each channel in turn as
channel 0 (rotation ``r`` puts channel ``r`` first). Here each sample becomes ``n_channels``
rows (row ``s * n_channels + r`` is sample ``s`` seen through rotation ``r``), all rows of both
branches run in one batched pass, and a preallocated cache holds every row's keys and values,
so a new step costs one token per row instead of the whole sequence.

A decoding step costs a fixed ~100 small tensor ops plus reading the whole cache once (the
single-query attention is memory-bound), so the weights are rearranged once, when the decoder
is built, to make every op count:

- both branches' weights are stacked on a leading axis of 2, so one ``baddbmm`` serves both;
- each LayerNorm's scale and shift are folded into the Linear that follows it, and the
  attention's ``1 / sqrt(head size)`` into the query projection;
- the 1 + n_channels token tables become one table, read with one ``embedding_bag`` per step.

A prompt is fed in one pass (causal ``scaled_dot_product_attention``). In its last layer every
position still computes keys and values for the cache, but only the last position goes on
through attention and the MLP: its output is the only one generation needs.

The decoder runs the backbone every two-branch network shares
(:class:`~chatemg.generators.model.TwoBranchBackbone`) and ends with the model's own final
projection, :meth:`~chatemg.generators.model.TwoBranchBackbone.readout`: ChatEMG's tied LM head
(logits over the vocabulary) or the variational model's mean and log-variance. What is done with
those outputs (the per-step draw) is the sampler's business (:mod:`chatemg.generators.sampling`).

The results equal the model's own forward pass up to float rounding (tested against the naive
samplers to 1e-4 in float32). The decoder snapshots the backbone's weights: build a new one
after the model changes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import nn
from torch.nn import functional as F

from chatemg.generators.model import Block, ChatEMGConfig, TwoBranchBackbone

BRANCHES = 2  # self, context: the leading axis of every stacked weight and activation


def cache_bytes_per_sample(
    config: ChatEMGConfig, length: int, dtype: torch.dtype = torch.float32
) -> int:
    """Bytes of key-value cache one sample needs to be completed to ``length`` steps."""
    itemsize = torch.empty((), dtype=dtype).element_size()
    per_row = config.n_layer * 2 * BRANCHES * (length - 1) * config.n_embd * itemsize
    return per_row * config.n_channels


def _folded(ln: nn.LayerNorm, linear: nn.Linear) -> tuple[torch.Tensor, torch.Tensor]:
    """``(W, b)`` with ``layer_norm(x) @ W + b == linear(ln(x))``, layer_norm without affine."""
    w = linear.weight.t()  # (in, out)
    shift = ln.bias if ln.bias is not None else torch.zeros_like(ln.weight)
    bias = linear.bias if linear.bias is not None else torch.zeros_like(w[0])
    return ln.weight[:, None] * w, shift @ w + bias


def _plain(linear: nn.Linear) -> tuple[torch.Tensor, torch.Tensor]:
    """``(W, b)`` with ``x @ W + b == linear(x)``."""
    w = linear.weight.t()  # (in, out)
    return w, linear.bias if linear.bias is not None else torch.zeros_like(w[0])


def _stack(pair: tuple[tuple[torch.Tensor, torch.Tensor], ...]) -> tuple[torch.Tensor, ...]:
    """Per-branch ``(W, b)`` -> stacked ``W (2, in, out)`` and ``b (2, 1, out)``."""
    (w_self, b_self), (w_ctx, b_ctx) = pair
    return torch.stack([w_self, w_ctx]).contiguous(), torch.stack([b_self, b_ctx])[:, None]


@dataclass(frozen=True)
class _StackedBlock:
    """One layer of both branches: ``x (2, rows, C)`` -> ``x @ w + b`` per branch."""

    w_qkv: torch.Tensor  # (2, C, 3C), ln_1 and the attention scale (on q) folded in
    b_qkv: torch.Tensor  # (2, 1, 3C)
    w_o: torch.Tensor  # (2, C, C)
    b_o: torch.Tensor  # (2, 1, C)
    w_fc: torch.Tensor  # (2, C, 4C), ln_2 folded in
    b_fc: torch.Tensor  # (2, 1, 4C)
    w_proj: torch.Tensor  # (2, 4C, C)
    b_proj: torch.Tensor  # (2, 1, C)
    eps: float

    @classmethod
    def of(cls, a: Block, b: Block) -> _StackedBlock:
        w_qkv, b_qkv = _stack((_folded(a.ln_1, a.attn.c_attn), _folded(b.ln_1, b.attn.c_attn)))
        C = w_qkv.size(1)
        q_scale = torch.ones_like(b_qkv)
        q_scale[..., :C] = (C // a.attn.n_head) ** -0.5  # softmax(q k / sqrt(hs))
        return cls(
            w_qkv * q_scale,
            b_qkv * q_scale,
            *_stack((_plain(a.attn.c_proj), _plain(b.attn.c_proj))),
            *_stack((_folded(a.ln_2, a.mlp.c_fc), _folded(b.ln_2, b.mlp.c_fc))),
            *_stack((_plain(a.mlp.c_proj), _plain(b.mlp.c_proj))),
            eps=a.ln_1.eps,
        )


class RotationDecoder:
    """The model's outputs for every rotation of every sample, one new time step at a time."""

    @torch.inference_mode()
    def __init__(self, model: TwoBranchBackbone) -> None:
        config = model.config
        n, V = config.n_channels, config.vocab_size
        self.config = config
        self.n_head = config.n_head
        # one token table: self rows [0, V), context channel c rows [(1 + c) V, (2 + c) V), and
        # a zero row that pads the self branch's bag of 1 token to n slots
        zero_row = torch.zeros_like(model.wte.weight[:1])
        self.table = torch.cat([model.wte.weight, model.wte_context.weight, zero_row])
        pad = self.table.size(0) - 1
        # bag slot j of rotation r: which channel it reads, and its row offset in the table
        rot = (torch.arange(n)[:, None] + torch.arange(n)) % n  # (r, j) -> (j + r) % n
        self_channel = torch.zeros(n, n, dtype=torch.long)
        self_channel[:, 0] = torch.arange(n)
        self_offset = torch.full((n, n), pad)
        self_offset[:, 0] = 0
        ctx_offset = ((1 + torch.arange(n)) * V).expand(n, n)
        device = self.table.device
        self.bag_channel = torch.stack([self_channel, rot]).to(device)  # (2, r, j)
        self.bag_keep = torch.stack([self_offset != pad, torch.ones(n, n, dtype=torch.bool)])
        self.bag_keep = self.bag_keep.long().to(device)  # 0 where the slot reads the zero row
        self.bag_offset = torch.stack([self_offset, ctx_offset]).to(device)  # (2, r, j)

        branches = (model.self_branch, model.context_branch)
        self.wpe = torch.stack([b.wpe.weight for b in branches])[:, None]  # (2, 1, block, C)
        self.blocks = [
            _StackedBlock.of(a, b) for a, b in zip(*(b.h for b in branches), strict=True)
        ]
        # head: ln_f of both branches folded into the first Linear of the head, (2C, C)
        latent: nn.Linear = model.head[0]
        ln_self, ln_ctx = (b.ln_f for b in branches)
        w = latent.weight.t()  # (2C, C): rows [0, C) read the self branch, [C, 2C) the context
        scale = torch.cat([ln_self.weight, ln_ctx.weight])
        shift = torch.cat([ln_self.bias, ln_ctx.bias]) if config.bias else torch.zeros_like(scale)
        self.w_head = (scale[:, None] * w).contiguous()
        self.b_head = shift @ w
        self.eps_f = ln_self.eps
        self.head_rest = model.head[1:]  # empty for head="linear"; GELU MLP for "mlp3"
        self.readout = model.readout  # the final projection: ChatEMG's tied LM head, or other
        self.n_outputs = model.n_outputs
        self.gelu_approximate = model.self_branch.h[0].mlp.gelu.approximate

    def new_cache(
        self, n_samples: int, length: int, storage: torch.Tensor | None = None
    ) -> torch.Tensor:
        """Uninitialised keys and values for ``n_samples`` samples and ``length`` positions.

        Carved from the front of ``storage`` (an earlier, at least as large cache) when given,
        so that chunk after chunk reuses one allocation instead of faulting in fresh pages.
        """
        c = self.config
        rows = n_samples * c.n_channels
        shape = (c.n_layer, 2, BRANCHES, rows, c.n_head, length, c.n_embd // c.n_head)
        if storage is not None:
            return storage.view(-1)[: math.prod(shape)].view(shape)
        return torch.empty(shape, dtype=self.table.dtype, device=self.table.device)

    def copy_prompts(self, prefix: torch.Tensor, cache: torch.Tensor) -> None:
        """Start every completion in ``cache`` from its prompt's positions in ``prefix``.

        ``prefix`` holds p prompts, ``cache`` m completions of each, prompt-major (sample
        ``i * m + j``): one broadcast copy, the prompt computed once for all m.
        """
        L, _, _, rows, nh, P, hs = prefix.shape
        n = self.config.n_channels
        p, m = rows // n, cache.size(3) // rows
        grouped = cache.view(L, 2, BRANCHES, p, m, n, nh, cache.size(-2), hs)
        grouped[..., :P, :] = prefix.view(L, 2, BRANCHES, p, 1, n, nh, P, hs)

    @torch.inference_mode()
    def __call__(self, tokens: torch.Tensor, cache: torch.Tensor, t0: int) -> torch.Tensor:
        """Feed steps ``tokens`` (S, T, n) at positions ``t0 .. t0 + T - 1``; return outputs.

        Writes their keys and values into ``cache`` (from :meth:`new_cache` for S samples) and
        returns the model's outputs (S * n, n_outputs) at the last position (ChatEMG: logits),
        row ``s * n + r`` predicting channel ``r`` of sample ``s``. Several steps at once (a
        prompt) only from ``t0 = 0``.
        """
        S, T, n = tokens.shape
        if T > 1 and t0 != 0:
            raise ValueError("several steps at once only from position 0 (the prompt)")
        R, C, nh = S * n, self.config.n_embd, self.n_head
        hs, t1 = C // nh, t0 + T
        bags = tokens[:, :, self.bag_channel].mul_(self.bag_keep).add_(self.bag_offset)
        bags = bags.permute(2, 0, 3, 1, 4).reshape(-1, n)  # (2 * R * T, n) rows of the table
        x = F.embedding_bag(bags, self.table, mode="sum").view(BRANCHES, R, T, C)
        x = (x + self.wpe[:, :, t0:t1]).view(BRANCHES, R * T, C)
        for blk, kv in zip(self.blocks, cache, strict=True):  # kv (2, 2, R, nh, Tmax, hs)
            h = F.layer_norm(x, (C,), eps=blk.eps)
            qkv = torch.baddbmm(blk.b_qkv, h, blk.w_qkv)  # (2, R * T, 3C)
            q = qkv[..., :C].view(BRANCHES * R, T, nh, hs).transpose(1, 2)  # (2R, nh, T, hs)
            kv[..., t0:t1, :] = (
                qkv[..., C:].view(BRANCHES, R, T, 2, nh, hs).permute(3, 0, 1, 4, 2, 5)
            )
            k = kv[0].view(BRANCHES * R, nh, -1, hs)[:, :, :t1]  # (2R, nh, t1, hs)
            v = kv[1].view(BRANCHES * R, nh, -1, hs)[:, :, :t1]  # (2R, nh, t1, hs)
            if T > 1 and blk is self.blocks[-1]:  # past the cache only the last step counts
                q, x, T = q[:, :, -1:], x.view(BRANCHES, R, T, C)[:, :, -1], 1
            if T == 1:  # one query a row: two batched mat-vecs beat SDPA's CPU flash kernel
                y = torch.matmul(torch.matmul(q, k.transpose(2, 3)).softmax(dim=-1), v)
            else:
                y = F.scaled_dot_product_attention(q, k, v, is_causal=True, scale=1.0)
            y = y.transpose(1, 2).reshape(BRANCHES, R * T, C)
            x = torch.baddbmm(x, y, blk.w_o).add_(blk.b_o)
            h = torch.baddbmm(blk.b_fc, F.layer_norm(x, (C,), eps=blk.eps), blk.w_fc)
            h = F.gelu(h, approximate=self.gelu_approximate)  # (2, R * T, 4C)
            x = torch.baddbmm(x, h, blk.w_proj).add_(blk.b_proj)
        x = F.layer_norm(x.view(BRANCHES, R, T, C)[:, :, -1], (C,), eps=self.eps_f)  # (2, R, C)
        z = torch.addmm(self.b_head, x.transpose(0, 1).reshape(R, BRANCHES * C), self.w_head)
        return self.readout(self.head_rest(z))  # (R, n_outputs)
