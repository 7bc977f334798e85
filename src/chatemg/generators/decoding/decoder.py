"""Inference-only two-branch network with a key-value cache over the channel rotations.

Generation needs, for every new step, the model's prediction for each channel in turn as
channel 0 (rotation ``r`` puts channel ``r`` first). Here each sample becomes ``n_channels``
rows, all rows of both branches run in one batched pass, and preallocated caches hold every
row's keys and values, written in place, so a new step costs one token per row instead of the
whole sequence.

A decoding step moves about as many bytes as it does arithmetic (on a CPU the two take
similar times, :mod:`chatemg.generators.decoding.cost` counts both and benchmarks/generation.md has
the measurements): single-query attention reads every cached key and value once per step.
Completions of one prompt share the prompt's keys and values, so those are computed once
(:meth:`prefill`), stored once (:meth:`new_prefix`) and read once per step for all the
completions decoded together (:meth:`step`); only each completion's generated positions are
their own (:meth:`new_suffix`). At 16 completions per prompt this cuts the bytes per window ~3x
for the CPU preset, 150-step prompts completed to 256 (:func:`~chatemg.generators.decoding.cost.
window_bytes`'s count).

The weights are rearranged once, when the decoder is built, to make every op count:

- both branches' weights are stacked on a leading axis of 2, so one ``baddbmm`` serves both;
- the query, key and value projections are one fused matmul;
- each LayerNorm's scale and shift are folded into the Linear that follows it, and the
  attention's ``1 / sqrt(head size)`` into the query projection;
- the 1 + n_channels token tables become one table, read with one ``embedding_bag`` per step.

A prompt is fed in one pass (causal ``scaled_dot_product_attention``). In its last layer every
position still computes keys and values for the cache, but only the last position goes on
through attention and the MLP: its output is the only one generation needs.

The decoder runs the backbone every two-branch network shares
(:class:`~chatemg.generators.networks.model.TwoBranchBackbone`) and ends with the model's own final
projection, :meth:`~chatemg.generators.networks.model.TwoBranchBackbone.readout`: ChatEMG's tied LM
head (logits over the vocabulary) or the variational model's mean and log-variance. What is done
with those outputs (the per-step draw) is the sampler's business
(:mod:`chatemg.generators.decoding.sampling`).

Why a second forward pass instead of the model's own blocks: those run one branch at a time,
keep no cache, and normalise before every Linear; a cached step through them would need
``model.py`` to carry the cache and would give up the stacked, fused and folded weights that
are the decoder's speed (benchmarks/generation.py measures it against the reference). What
keeps the two passes in step instead: the decoder reads every setting from the model's own
modules (each LayerNorm's eps and bias, each GELU's variant, each Linear's bias), refuses a
network holding a module type it does not reproduce (:data:`DECODED_MODULES`), and one test
(``test_the_decoders_pass_is_the_models_own_forward`` in ``tests/test_generator_attention.py``)
checks its outputs against the model's forward on every variant of the network, settings moved
off their defaults included, so a change to either that the other does not follow fails it.

The results equal the model's own forward pass up to float rounding. The decoder snapshots the
backbone's weights: build a new one after the model changes.

A model whose channels are drawn jointly (``ChatEMGConfig.joint_channels``) needs, for channel
``k``, the changes of the channels drawn before it at the same step, which the pass over the
rotations cannot know: for such a model the decoder's outputs are the head's first (latent)
layer, one row per (sample, rotation) as always, and the sampler finishes the head channel by
channel (:meth:`~chatemg.generators.networks.model.ChatEMG.joint_logits`). The transformer pass
and its cache are the same.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import torch
from torch import nn
from torch.nn import functional as F

from chatemg.generators.decoding.attention import attend, attend_portable, merge
from chatemg.generators.decoding.cost import BRANCHES
from chatemg.generators.networks.channels import rotation_orders
from chatemg.generators.networks.model import (
    MLP,
    Block,
    Branch,
    CausalSelfAttention,
    TwoBranchBackbone,
)

#: How a decoding step stores a layer's new keys and values and attends to its generated
#: positions: ``(kv_s, new, q) -> (y, lse)`` (:meth:`RotationDecoder.decode`).
OwnAttention = Callable[
    [torch.Tensor, torch.Tensor, torch.Tensor], tuple[torch.Tensor, torch.Tensor]
]

#: The module types the decoder's own pass reproduces where it rewrites the network: both
#: branches and the head's first (latent) layer. The rest of the head and the readout are the
#: model's own modules, called as they are. A network holding another type there is refused,
#: since its layer would silently be left out: teach the decoder first, then add it here.
DECODED_MODULES: frozenset[type[nn.Module]] = frozenset(
    {Branch, Block, CausalSelfAttention, MLP}
    | {nn.ModuleList, nn.Embedding, nn.LayerNorm, nn.Linear, nn.GELU, nn.Dropout}
)


def _plain(linear: nn.Linear) -> tuple[torch.Tensor, torch.Tensor]:
    """``(W, b)`` with ``x @ W + b == linear(x)``."""
    w = linear.weight.t()  # (in, out)
    return w, linear.bias if linear.bias is not None else torch.zeros_like(w[0])


def _affine(ln: nn.LayerNorm) -> tuple[torch.Tensor, torch.Tensor]:
    """A LayerNorm's scale and shift (zeros where it has no bias)."""
    return ln.weight, ln.bias if ln.bias is not None else torch.zeros_like(ln.weight)


def _folded(
    scale: torch.Tensor, shift: torch.Tensor, linear: nn.Linear
) -> tuple[torch.Tensor, torch.Tensor]:
    """``(W, b)`` with ``x @ W + b == linear(x * scale + shift)``: a LayerNorm's affine folded
    into the Linear after it, so the decoder normalises without one."""
    w, bias = _plain(linear)
    return scale[:, None] * w, shift @ w + bias


def _stack(pair: tuple[tuple[torch.Tensor, torch.Tensor], ...]) -> tuple[torch.Tensor, ...]:
    """Per-branch ``(W, b)`` -> stacked ``W (2, in, out)`` and ``b (2, 1, out)``."""
    (w_self, b_self), (w_ctx, b_ctx) = pair
    return torch.stack([w_self, w_ctx]).contiguous(), torch.stack([b_self, b_ctx])[:, None]


_GELU_K0 = math.sqrt(8 / math.pi)
_GELU_K1 = _GELU_K0 * 0.044715


def _gelu_tanh_(x: torch.Tensor) -> torch.Tensor:
    """``F.gelu(x, approximate="tanh")``, computed in place as ``x * sigmoid(2 z)`` (the same
    function: ``(1 + tanh z) / 2 = sigmoid(2 z)``): on CPU ``tanh`` costs more than
    ``sigmoid``, so the four-op form beats the fused kernel (benchmarks/kernels.md)."""
    z = x * x
    return x.mul_(z.mul_(_GELU_K1).add_(_GELU_K0).mul_(x).sigmoid_())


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
    eps_1: float  # ln_1's
    eps_2: float  # ln_2's
    gelu_approximate: str  # the MLP's GELU: "tanh" or "none"

    @classmethod
    def of(cls, a: Block, b: Block) -> _StackedBlock:
        w_qkv, b_qkv = _stack(
            (_folded(*_affine(a.ln_1), a.attn.c_attn), _folded(*_affine(b.ln_1), b.attn.c_attn))
        )
        C = w_qkv.size(1)
        q_scale = torch.ones_like(b_qkv)
        q_scale[..., :C] = (C // a.attn.n_head) ** -0.5  # softmax(q k / sqrt(hs))
        return cls(
            w_qkv * q_scale,
            b_qkv * q_scale,
            *_stack((_plain(a.attn.c_proj), _plain(b.attn.c_proj))),
            *_stack((_folded(*_affine(a.ln_2), a.mlp.c_fc), _folded(*_affine(b.ln_2), b.mlp.c_fc))),
            *_stack((_plain(a.mlp.c_proj), _plain(b.mlp.c_proj))),
            eps_1=a.ln_1.eps,
            eps_2=a.ln_2.eps,
            gelu_approximate=a.mlp.gelu.approximate,
        )


class RotationDecoder:
    """The model's outputs for every rotation of every sample, one new time step at a time."""

    @torch.inference_mode()
    def __init__(self, model: TwoBranchBackbone) -> None:
        config = model.config
        if config.n_intents:  # its intent embedding would be silently left out
            raise ValueError("the decoder takes an unconditioned model: pass model.for_intent(i)")
        rewritten = [*model.self_branch.modules(), *model.context_branch.modules(), model.head[0]]
        unknown = sorted({type(m).__name__ for m in rewritten if type(m) not in DECODED_MODULES})
        if unknown:
            raise ValueError(f"the decoder does not reproduce {unknown}: see DECODED_MODULES")
        n, V = config.n_channels, config.vocab_size
        self.config = config
        self.n_head = config.n_head
        # one token table: self rows [0, V), context channel c rows [(1 + c) V, (2 + c) V), and
        # a zero row that pads the self branch's bag of 1 token to n slots
        zero_row = torch.zeros_like(model.wte.weight[:1])
        self.table = torch.cat([model.wte.weight, model.wte_context.weight, zero_row])
        pad = self.table.size(0) - 1
        # bag slot j of rotation r: which channel it reads, and its row offset in the table
        rot = rotation_orders(n)  # (r, j) -> (j + r) % n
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
        # head: ln_f of both branches folded into the first Linear of the head, (2C, C) whose
        # rows [0, C) read the self branch, [C, 2C) the context branch
        (scale_self, shift_self), (scale_ctx, shift_ctx) = (_affine(b.ln_f) for b in branches)
        scale, shift = torch.cat([scale_self, scale_ctx]), torch.cat([shift_self, shift_ctx])
        w_head, self.b_head = _folded(scale, shift, model.head[0])
        self.w_head = w_head.contiguous()
        self.eps_f = model.self_branch.ln_f.eps
        self.head_rest = model.head[1:]  # empty for head="linear"; GELU MLP for "mlp3"
        self.readout = model.readout  # the final projection: ChatEMG's tied LM head, or other
        self.n_outputs = model.n_outputs
        # joint draw: the outputs are the latent layer's, the sampler finishes the head
        self.joint = bool(getattr(config, "joint_channels", False))

    def _carve(self, shape: tuple[int, ...], storage: torch.Tensor | None) -> torch.Tensor:
        """An uninitialised tensor of ``shape``, from the front of ``storage`` when given, so
        that chunk after chunk reuses one allocation instead of faulting in fresh pages."""
        if storage is not None:
            return storage.view(-1)[: math.prod(shape)].view(shape)
        return torch.empty(shape, dtype=self.table.dtype, device=self.table.device)

    def new_prefix(
        self, n_prompts: int, prompt_length: int, storage: torch.Tensor | None = None
    ) -> torch.Tensor:
        """Keys and values of ``n_prompts`` prompts, stored once however many completions
        each gets: (n_layer, 2, BRANCHES, n_prompts, n_channels, n_head, prompt_length, hs)."""
        c = self.config
        shape = (c.n_layer, 2, BRANCHES, n_prompts, c.n_channels, c.n_head, prompt_length)
        return self._carve((*shape, c.n_embd // c.n_head), storage)

    def new_suffix(
        self,
        n_prompts: int,
        n_completions: int,
        positions: int,
        storage: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """Keys and values of the generated positions of ``n_completions`` completions of each
        of ``n_prompts`` prompts, one row per (branch, prompt, rotation, completion):
        (n_layer, 2, rows, n_head, positions, hs); ``storage``: an earlier suffix."""
        c = self.config
        rows = BRANCHES * n_prompts * c.n_channels * n_completions
        shape = (c.n_layer, 2, rows, c.n_head, max(1, positions), c.n_embd // c.n_head)
        return self._carve(shape, storage)

    def _embed(self, tokens: torch.Tensor, portable: bool = False) -> torch.Tensor:
        """Both branches' token sums of ``tokens`` (a, b, n): (2 * a * n * b, C), rows
        ordered (branch, a, rotation, b); ``portable``: a gather and a sum instead of
        ``embedding_bag``, which the ONNX exporter lowers to a loop over the rows."""
        n = self.config.n_channels
        bags = tokens[..., self.bag_channel].mul_(self.bag_keep).add_(self.bag_offset)
        bags = bags.permute(2, 0, 3, 1, 4).reshape(-1, n)  # (a, b, 2, r, j) -> (2, a, r, b, j)
        if portable:
            return F.embedding(bags, self.table).sum(dim=1)
        return F.embedding_bag(bags, self.table, mode="sum")

    def _finish_block(self, blk: _StackedBlock, x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
        """Everything after attention: output projection, residual, MLP, residual."""
        C = self.config.n_embd
        x = torch.baddbmm(x, y, blk.w_o).add_(blk.b_o)
        h = torch.baddbmm(blk.b_fc, F.layer_norm(x, (C,), eps=blk.eps_2), blk.w_fc)
        h = _gelu_tanh_(h) if blk.gelu_approximate == "tanh" else F.gelu(h)  # (2, rows, 4C)
        return torch.baddbmm(x, h, blk.w_proj).add_(blk.b_proj)

    def _head(self, x: torch.Tensor, current: torch.Tensor, previous: torch.Tensor) -> torch.Tensor:
        """Both branches' last hidden states (2, R, C) and each row's current and previous
        channel-0 values (R,) -> the model's outputs (R, n_outputs); for a joint model the
        head's latent layer (R, C), which the sampler finishes (module doc)."""
        R, C = x.size(1), self.config.n_embd
        x = F.layer_norm(x, (C,), eps=self.eps_f)
        z = torch.addmm(self.b_head, x.transpose(0, 1).reshape(R, BRANCHES * C), self.w_head)
        if self.joint:
            return z
        return self.readout(self.head_rest(z), current, previous)

    @torch.inference_mode()
    def prefill(self, prompts: torch.Tensor, prefix: torch.Tensor) -> torch.Tensor:
        """Feed whole prompts (p, P, n) in one pass; their keys and values go into ``prefix``
        (:meth:`new_prefix`). Returns the outputs (p * n, n_outputs) predicting step P, row
        ``i * n + r`` for channel ``r`` of prompt ``i``.

        In the last layer every position still computes keys and values for the cache, but
        only the last position goes on through attention and the MLP.
        """
        S, T, n = prompts.shape
        R, C, nh = S * n, self.config.n_embd, self.n_head
        hs = C // nh
        x = self._embed(prompts).view(BRANCHES, R, T, C)
        x = (x + self.wpe[:, :, :T]).view(BRANCHES, R * T, C)
        for blk, kv in zip(self.blocks, prefix, strict=True):  # kv (2, 2, p, n, nh, P, hs)
            h = F.layer_norm(x, (C,), eps=blk.eps_1)
            qkv = torch.baddbmm(blk.b_qkv, h, blk.w_qkv)  # (2, R * T, 3C)
            q = qkv[..., :C].view(BRANCHES * R, T, nh, hs).transpose(1, 2)  # (2R, nh, T, hs)
            kv.view(2, BRANCHES, R, nh, T, hs)[:] = (
                qkv[..., C:].view(BRANCHES, R, T, 2, nh, hs).permute(3, 0, 1, 4, 2, 5)
            )
            k = kv[0].view(BRANCHES * R, nh, T, hs)
            v = kv[1].view(BRANCHES * R, nh, T, hs)
            if blk is self.blocks[-1]:  # past the cache only the last step counts
                q, x = q[:, :, -1:], x.view(BRANCHES, R, T, C)[:, :, -1]
                y = attend(q, k, v)[0]
            else:
                y = F.scaled_dot_product_attention(q, k, v, is_causal=True, scale=1.0)
            y = y.transpose(1, 2).reshape(BRANCHES, -1, C)
            x = self._finish_block(blk, x, y)
        previous = prompts[:, -2] if T > 1 else prompts[:, -1]  # as previous_values() has it
        return self._head(x, prompts[:, -1].reshape(R), previous.reshape(R))  # rows (p, n)

    @torch.inference_mode()
    def step(
        self,
        tokens: torch.Tensor,
        previous: torch.Tensor,
        t: int,
        prefix: torch.Tensor,
        suffix: torch.Tensor,
    ) -> torch.Tensor:
        """Feed one step ``tokens`` (p, m, n) at position ``t`` for m completions of each of p
        prompts, ``previous`` (p, m, n) the tokens at ``t - 1``; return the outputs
        (p * m * n, n_outputs) predicting step ``t + 1``, row ``(i * m + j) * n + r`` for
        channel ``r`` of completion ``j`` of prompt ``i``.

        ``prefix`` (:meth:`new_prefix`) holds the p prompts, ``suffix`` (:meth:`new_suffix`)
        the completions' positions before ``t``; this step's keys and values are written into
        it. Shared-prefix attention (:mod:`chatemg.generators.decoding.attention`): each head's m
        queries attend to their prompt's keys in one pass, so the prompt is read once per
        step, not once per completion; each row's query attends to its own positions; the two
        merge by their log-sum-exps into exactly single-sequence attention.

        The generated positions so far are a slice whose length grows with ``t``, so every
        step has other shapes: right for eager execution, not for a compiler, which
        :mod:`chatemg.generators.decoding.static_decoder` serves with the same pass at fixed shapes.
        """
        own = t - prefix.size(-2)  # this step's place among the generated positions

        def attend_own(
            kv_s: torch.Tensor, new: torch.Tensor, q: torch.Tensor
        ) -> tuple[torch.Tensor, torch.Tensor]:
            kv_s[:, :, :, own] = new  # kv_s (2, B, nh, T, hs)
            return attend(q, kv_s[0, :, :, : own + 1], kv_s[1, :, :, : own + 1])

        return self.decode(tokens, previous, self.wpe[:, :, t], prefix, suffix, attend_own)

    def decode(
        self,
        tokens: torch.Tensor,
        previous: torch.Tensor,
        wpe: torch.Tensor,
        prefix: torch.Tensor | Sequence[Sequence[torch.Tensor]],
        suffix: torch.Tensor | Sequence[torch.Tensor] | Sequence[Sequence[torch.Tensor]],
        attend_own: OwnAttention,
        portable: bool = False,
    ) -> torch.Tensor:
        """:meth:`step`'s pass, given the step's position embeddings ``wpe`` (2, 1, C) and
        ``attend_own(kv_s, new, q)``, which stores this step's keys and values ``new``
        (2, B, nh, hs) in a layer's suffix ``kv_s`` and attends the queries ``q``
        (B, nh, 1, hs) to every generated position so far, this step's included: the one
        thing the growing and the static cache do differently. ``prefix`` and ``suffix`` yield
        one layer's cache after another: a tensor, the static step's one tensor per layer, or
        the ONNX step's (keys, values) per layer, each its own graph input.
        ``portable``: the same pass in ops an exporter lowers well (the ONNX step,
        :mod:`~chatemg.generators.decoding.onnx_engine`): the prompt attention in plain ops
        (:func:`~chatemg.generators.decoding.attention.attend_portable`) instead of the fused
        CPU kernel, and the token sums without ``embedding_bag``."""
        p, m, n = tokens.shape
        R, C, nh = p * n * m, self.config.n_embd, self.n_head
        hs = C // nh
        G, B = BRANCHES * p * n, BRANCHES * R  # (branch, prompt, rotation) and all rows
        x = self._embed(tokens, portable).view(BRANCHES, R, C)  # rows (p, n, m)
        attend_prompt = attend_portable if portable else attend
        x = x.add_(wpe)
        for blk, kv_p, kv_s in zip(self.blocks, prefix, suffix, strict=True):
            P = kv_p[0].size(-2)
            h = F.layer_norm(x, (C,), eps=blk.eps_1)
            qkv = torch.baddbmm(blk.b_qkv, h, blk.w_qkv).view(B, 3, nh, hs)
            q = qkv[:, 0]  # (B, nh, hs)
            y_own, lse_own = attend_own(kv_s, qkv[:, 1:].transpose(0, 1), q.view(B, nh, 1, hs))
            y_prompt, lse_prompt = attend_prompt(  # (G, nh, m, hs): m queries per head, shared keys
                q.view(G, m, nh, hs).transpose(1, 2),
                kv_p[0].view(G, nh, P, hs),
                kv_p[1].view(G, nh, P, hs),
            )
            y = merge(
                y_prompt.transpose(1, 2), lse_prompt.transpose(1, 2),
                y_own.view(G, m, nh, hs), lse_own.view(G, m, nh),
            )  # fmt: skip
            x = self._finish_block(blk, x, y.reshape(BRANCHES, R, C))
        x = x.view(BRANCHES, p, n, m, C).transpose(2, 3).reshape(BRANCHES, R, C)
        return self._head(x, tokens.reshape(R), previous.reshape(R))  # rows (p, m, n)
