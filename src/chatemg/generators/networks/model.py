"""The ChatEMG generator: a two-branch causal transformer over 8-channel EMG tokens.

Read top to bottom like nanoGPT's ``model.py``: attention, MLP, block, one branch, the config,
the backbone both generators share, the ChatEMG model. Each time step is 8 integers in
``0..999`` (one per electrode). The model predicts the next value of channel 0 only; generation
gets the other channels by rotating the electrodes so each one in turn sits at index 0
(``channels.rotate_channels``, ``sampling``).

- *self branch*: channel 0's token embedding + a learned position embedding.
- *context branch*: all 8 channels, each through its own token embedding, summed, + a learned
  position embedding. The 8 tables are stored as one ``(8 * vocab, n_embd)`` table with a row
  offset per channel: the same function as 8 ``nn.Embedding`` modules, but one gather.
- *head*: the two branch outputs are concatenated per step (``2 * n_embd``) and mapped to
  ``n_embd``, then the LM head (weight tied to the self branch's token embedding) gives logits.
  ``head="linear"`` is the reference code (one bias-free ``Linear(2C, C)``); ``head="mlp3"`` is
  the paper's 3-layer fully connected head, counted as ``Linear(2C, C)``-GELU-``Linear(C, C)``-
  GELU and the tied LM head as the third layer.

:class:`TwoBranchBackbone` is everything up to the head's latent layer; a subclass adds the
readout (the final projection): :class:`ChatEMG` the tied LM head (logits over the 1000 values),
the variational alternative (:mod:`chatemg.generators.variational`) a mean and a log-variance.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any, Literal

import torch
from torch import nn
from torch.nn import functional as F

from chatemg.paper import WINDOW_LENGTH
from chatemg.recording import N_CHANNELS, VALUE_MAX


class CausalSelfAttention(nn.Module):
    def __init__(self, config: ChatEMGConfig) -> None:
        super().__init__()
        # key, query, value projections for all heads, fused in one matmul
        self.c_attn = nn.Linear(config.n_embd, 3 * config.n_embd, bias=config.bias)
        self.c_proj = nn.Linear(config.n_embd, config.n_embd, bias=config.bias)
        self.resid_dropout = nn.Dropout(config.dropout)
        self.n_head = config.n_head
        self.dropout = config.attention_dropout  # on the attention weights, inside SDPA

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        B, T, C = x.size()
        q, k, v = self.c_attn(x).split(C, dim=2)
        q = q.view(B, T, self.n_head, C // self.n_head).transpose(1, 2)  # (B, nh, T, hs)
        k = k.view(B, T, self.n_head, C // self.n_head).transpose(1, 2)  # (B, nh, T, hs)
        v = v.view(B, T, self.n_head, C // self.n_head).transpose(1, 2)  # (B, nh, T, hs)
        dropout_p = self.dropout if self.training else 0.0
        y = F.scaled_dot_product_attention(q, k, v, dropout_p=dropout_p, is_causal=True)
        y = y.transpose(1, 2).contiguous().view(B, T, C)  # re-assemble heads side by side
        return self.resid_dropout(self.c_proj(y))


class MLP(nn.Module):
    def __init__(self, config: ChatEMGConfig) -> None:
        super().__init__()
        self.c_fc = nn.Linear(config.n_embd, 4 * config.n_embd, bias=config.bias)
        self.gelu = nn.GELU(approximate="tanh")  # the reference's `new_gelu`
        self.c_proj = nn.Linear(4 * config.n_embd, config.n_embd, bias=config.bias)
        self.dropout = nn.Dropout(config.dropout)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.dropout(self.c_proj(self.gelu(self.c_fc(x))))


class Block(nn.Module):
    """Pre-LayerNorm transformer block."""

    def __init__(self, config: ChatEMGConfig) -> None:
        super().__init__()
        self.ln_1 = nn.LayerNorm(config.n_embd, bias=config.bias)
        self.attn = CausalSelfAttention(config)
        self.ln_2 = nn.LayerNorm(config.n_embd, bias=config.bias)
        self.mlp = MLP(config)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = x + self.attn(self.ln_1(x))
        return x + self.mlp(self.ln_2(x))


class Branch(nn.Module):
    """Token embeddings (computed by the caller) + learned positions -> blocks -> LayerNorm."""

    def __init__(self, config: ChatEMGConfig) -> None:
        super().__init__()
        self.wpe = nn.Embedding(config.block_size, config.n_embd)
        self.drop = nn.Dropout(config.dropout)
        self.h = nn.ModuleList([Block(config) for _ in range(config.n_layer)])
        self.ln_f = nn.LayerNorm(config.n_embd, bias=config.bias)

    def forward(self, tok_emb: torch.Tensor) -> torch.Tensor:
        pos = torch.arange(tok_emb.size(1), device=tok_emb.device)  # (T,)
        x = self.drop(tok_emb + self.wpe(pos))  # (B, T, C)
        for block in self.h:
            x = block(x)
        return self.ln_f(x)


@dataclass(frozen=True)
class ChatEMGConfig:
    """Shape of a ChatEMG generator; every field is a hyperparameter worth recording.

    ``dropout`` applies to the embeddings, the residual branches and the head; ``attn_dropout``
    to the attention weights (``None``: the same as ``dropout``, as in the reference code). They
    are separate because of cost, not modelling: on CPU ``F.scaled_dot_product_attention`` with
    ``dropout_p > 0`` has no fused kernel and falls back to the math path that materialises
    every (T, T) attention matrix, so a training step of the ``chatemg`` preset takes several
    times longer (the measurement is in ``benchmarks/generator_sweep.md``).
    The CPU ``chatemg`` preset therefore keeps dropout 0.2 everywhere else and turns attention
    dropout off; ``chatemg_paper`` keeps the reference's 0.2, which fused CUDA kernels make cheap.
    """

    n_layer: int = 4  # blocks per branch
    n_head: int = 4
    n_embd: int = 64
    block_size: int = WINDOW_LENGTH  # longest sequence (time steps) the model sees
    vocab_size: int = VALUE_MAX + 1  # envelope values 0..999
    n_channels: int = N_CHANNELS
    dropout: float = 0.2
    attn_dropout: float | None = None  # None: the same as ``dropout``
    bias: bool = True  # biases in the blocks' Linears and LayerNorms, like GPT-2
    head: Literal["linear", "mlp3"] = "linear"
    # "learned": random value embeddings (the reference); "smooth": see smooth_value_features
    value_embedding: Literal["learned", "smooth"] = "learned"
    # > 0: one model for that many intents, an intent embedding added to both branches' inputs
    n_intents: int = 0
    # a learned logit per change from the current value (ChatEMG.step_logits), started at the
    # training chunks' log-histogram of one-step changes (ChatEMG.start_step_prior)
    step_prior: bool = False
    # > 0 (with step_prior): one row of those logits per previous change, clipped to
    # -momentum_reach..momentum_reach, started at the momentum floor (scores.momentum_floor)
    momentum_reach: int = 0

    def __post_init__(self) -> None:
        if self.n_embd % self.n_head != 0:
            raise ValueError(f"n_embd ({self.n_embd}) must be a multiple of n_head ({self.n_head})")
        if self.head not in ("linear", "mlp3"):
            raise ValueError(f"head must be 'linear' or 'mlp3', got {self.head!r}")
        if self.value_embedding not in ("learned", "smooth"):
            raise ValueError(
                f"value_embedding must be 'learned' or 'smooth', got {self.value_embedding!r}"
            )
        if self.momentum_reach < 0 or (self.momentum_reach and not self.step_prior):
            raise ValueError(
                f"momentum_reach must be 0, or > 0 with step_prior=True; got {self.momentum_reach}"
            )
        for name in ("dropout", "attn_dropout"):
            p = getattr(self, name)
            if p is not None and not 0.0 <= p < 1.0:
                raise ValueError(f"{name} must lie in [0, 1), got {p}")

    @property
    def attention_dropout(self) -> float:
        """The dropout probability on the attention weights (``attn_dropout`` resolved)."""
        return self.dropout if self.attn_dropout is None else self.attn_dropout


PRESETS: dict[str, ChatEMGConfig] = {
    # the paper and reference code: 12 blocks per branch, 8 heads, width 256 (~21.5M parameters)
    "chatemg_paper": ChatEMGConfig(n_layer=12, n_head=8, n_embd=256, dropout=0.2),
    # the same architecture sized so one intent model trains in minutes on 2 CPU cores; no
    # attention dropout, whose CPU kernel makes a step ~4-5x slower (ChatEMGConfig docstring)
    "chatemg": ChatEMGConfig(n_layer=4, n_head=4, n_embd=64, dropout=0.2, attn_dropout=0.0),
    # for tests: every code path, milliseconds per forward pass
    "chatemg_tiny": ChatEMGConfig(n_layer=2, n_head=2, n_embd=16, block_size=64, dropout=0.0),
}


def smooth_value_features(n_values: int, dim: int) -> torch.Tensor:
    """``(n_values, dim)`` cosines and sines of the value at geometrically spaced frequencies.

    Values are 1000 unordered classes to a randomly initialised embedding: nothing tells the
    model that 53 is near 54, and rarely seen rows stay random. With these rows the dot
    product of two values' embeddings is ``sum_k cos(w_k (u - v))``, a kernel that peaks at
    ``u = v`` and falls with ``|u - v|`` (frequencies from one cycle over the range to one
    radian per value), so a tied LM head that passes the current value's embedding through
    scores the values near it highest: "the next value is near this one" is where training
    starts instead of what it must first discover.
    """
    pairs = dim // 2
    omega = torch.logspace(math.log10(math.pi / n_values), 0.0, pairs)
    angle = torch.arange(n_values, dtype=torch.float32)[:, None] * omega[None]
    features = torch.zeros(n_values, dim)
    features[:, 0 : 2 * pairs : 2], features[:, 1 : 2 * pairs : 2] = angle.cos(), angle.sin()
    return features


def preset(name: str, **overrides: Any) -> ChatEMGConfig:
    """A named configuration from :data:`PRESETS`, with fields optionally overridden."""
    if name not in PRESETS:
        raise ValueError(f"unknown ChatEMG preset {name!r}; known: {sorted(PRESETS)}")
    return replace(PRESETS[name], **overrides)


class TwoBranchBackbone(nn.Module):
    """Both branches and the head's latent layer; a subclass adds the readout.

    A subclass defines :meth:`_make_readout` (register the final projection; it runs before the
    weights are initialised, so every layer gets the same init), :meth:`readout` (latent
    ``(..., n_embd)`` -> outputs ``(..., n_outputs)``), :attr:`n_outputs` and ``forward``.
    The cached sampler (:class:`~chatemg.generators.decoding.decoder.RotationDecoder`) works for any
    subclass: it runs the backbone itself and ends with the model's :meth:`readout`.
    """

    def __init__(self, config: ChatEMGConfig) -> None:
        super().__init__()
        self.config = config
        C, V = config.n_embd, config.vocab_size
        self.wte = nn.Embedding(V, C)  # self branch: channel 0's tokens
        self.wte_context = nn.Embedding(config.n_channels * V, C)  # one V-row table per channel
        self.register_buffer(
            "channel_offsets", torch.arange(config.n_channels) * V, persistent=False
        )
        self.self_branch = Branch(config)
        self.context_branch = Branch(config)
        self.head = self._make_head(config)
        if config.n_intents:
            self.wie = nn.Embedding(config.n_intents, C)  # added to both branches' inputs
        self._make_readout()

        self.apply(self._init_weights)
        # GPT-2: scale the residual projections by 1/sqrt(number of residual additions)
        for name, p in self.named_parameters():
            if name.endswith("c_proj.weight"):
                nn.init.normal_(p, mean=0.0, std=0.02 / math.sqrt(2 * config.n_layer))
        if config.value_embedding == "smooth":
            self._init_smooth_values()

    #: The current value's logit at init with smooth values (``_init_smooth_values``), in
    #: nats above the mean logit: a peaked but not certain first guess.
    SMOOTH_PEAK_LOGIT = 11.0

    @torch.no_grad()
    def _init_smooth_values(self) -> None:
        """Every value table starts as :func:`smooth_value_features`; a linear head starts by
        passing the self branch through (a scaled identity), so with a tied LM head the
        untrained model already predicts values near the current one. A model with a step
        prior gets that guess from the prior instead, so its head keeps the random init."""
        C, V = self.config.n_embd, self.config.vocab_size
        features = smooth_value_features(V, C)
        self.wte.weight.copy_(features)
        self.wte_context.weight.copy_(features.repeat(self.config.n_channels, 1))
        if self.config.head == "linear" and not self.config.step_prior:
            latent = self.head[0].weight  # (C, 2C): [self branch | context branch]
            # LayerNorm makes the branch output ~ sqrt(2) x the features, whose dot product
            # with themselves is C / 2: this scale puts the peak at SMOOTH_PEAK_LOGIT
            latent[:, :C] = math.sqrt(2) * self.SMOOTH_PEAK_LOGIT / C * torch.eye(C)

    def _make_readout(self) -> None:
        """Register the final projection (called by ``__init__`` before weight init)."""
        raise NotImplementedError

    def readout(
        self, latent: torch.Tensor, current: torch.Tensor, previous: torch.Tensor
    ) -> torch.Tensor:
        """The head's output ``(..., n_embd)`` -> the model's outputs ``(..., n_outputs)``;
        ``current`` (...) int64 holds the channel-0 value each prediction follows and
        ``previous`` the value one step before it (:func:`previous_values`)."""
        raise NotImplementedError

    @property
    def n_outputs(self) -> int:
        """Numbers the model predicts per step (the size of :meth:`readout`'s last axis)."""
        raise NotImplementedError

    @staticmethod
    def _make_head(config: ChatEMGConfig) -> nn.Sequential:
        C = config.n_embd
        latent = nn.Linear(2 * C, C, bias=False)  # bias-free as in the reference code
        if config.head == "linear":
            return nn.Sequential(latent)
        return nn.Sequential(
            latent,
            nn.GELU(approximate="tanh"),
            nn.Dropout(config.dropout),
            nn.Linear(C, C, bias=config.bias),
            nn.GELU(approximate="tanh"),
            nn.Dropout(config.dropout),
        )

    @staticmethod
    def _init_weights(module: nn.Module) -> None:
        if isinstance(module, nn.Linear):
            nn.init.normal_(module.weight, mean=0.0, std=0.02)
            if module.bias is not None:
                nn.init.zeros_(module.bias)
        elif isinstance(module, nn.Embedding):
            nn.init.normal_(module.weight, mean=0.0, std=0.02)

    def num_params(self) -> int:
        """Number of parameters, a tied weight counted once."""
        return sum(p.numel() for p in self.parameters())

    def features(self, idx: torch.Tensor, intent: torch.Tensor | None = None) -> torch.Tensor:
        """``idx`` (B, T, n_channels) int64 -> concatenated branch outputs (B, T, 2 * n_embd).

        An intent-conditioned model (``n_intents > 0``) needs ``intent`` (B,) int64.
        """
        _, steps, n_ch = idx.size()
        if n_ch != self.config.n_channels or steps > self.config.block_size:
            raise ValueError(
                f"idx must be (B, T <= {self.config.block_size}, {self.config.n_channels}), "
                f"got {tuple(idx.shape)}"
            )
        self_emb = self.wte(idx[:, :, 0])  # (B, T, C)
        ctx_emb = self.wte_context(idx + self.channel_offsets).sum(dim=2)  # (B, T, C)
        if self.config.n_intents:
            if intent is None:
                raise ValueError("an intent-conditioned model needs the intent of each sequence")
            condition = self.wie(intent)[:, None]  # (B, 1, C): the same at every step
            self_emb, ctx_emb = self_emb + condition, ctx_emb + condition
        x_self = self.self_branch(self_emb)
        x_context = self.context_branch(ctx_emb)
        return torch.cat((x_self, x_context), dim=2)  # (B, T, 2C)

    def for_intent(self, intent: int) -> TwoBranchBackbone:
        """An unconditioned copy of a conditioned model that always generates ``intent``.

        The intent embedding is added at every step, as the position embeddings are, so
        folding it into both branches' position tables gives the same network without the
        intent input: what the cached sampler and the per-intent benchmark interface take.
        """
        if not self.config.n_intents:
            raise ValueError("for_intent() needs an intent-conditioned model (n_intents > 0)")
        plain = type(self)(replace(self.config, n_intents=0))
        state = {k: v for k, v in self.state_dict().items() if not k.startswith("wie.")}
        shift = self.wie.weight[intent].detach()
        for branch in ("self_branch", "context_branch"):
            state[f"{branch}.wpe.weight"] = state[f"{branch}.wpe.weight"] + shift
        plain.load_state_dict(state)
        return plain.train(self.training)

    def next_output(self, idx: torch.Tensor) -> torch.Tensor:
        """Outputs (B, n_outputs) at the last step only: what the reference sampler uses."""
        latent = self.head(self.features(idx)[:, -1])
        return self.readout(latent, idx[:, -1, 0], previous_values(idx[:, -2:, 0])[:, -1])

    def param_groups(self, weight_decay: float) -> list[dict[str, Any]]:
        """AdamW groups: decay the >= 2-D weights (matmuls, embeddings), not biases and norms."""
        params = [p for p in self.parameters() if p.requires_grad]
        return [
            {"params": [p for p in params if p.dim() >= 2], "weight_decay": weight_decay},
            {"params": [p for p in params if p.dim() < 2], "weight_decay": 0.0},
        ]


def previous_values(values: torch.Tensor) -> torch.Tensor:
    """``values`` (B, T) -> the value one step before each (B, T); the first step, which has
    none, counts as its own previous value (a previous change of 0), so training and the
    cached decoder agree on every position, a one-step prompt included."""
    return torch.cat((values[:, :1], values[:, :-1]), dim=1)


class ChatEMG(TwoBranchBackbone):
    """Next value of channel 0 at every time step, from channel 0 alone and from all channels.

    With ``step_prior`` the logit of value ``v`` after the current value ``u`` also gets
    ``step_logits[row, v - u + vocab - 1]``, one learned number per change. Started at the
    training chunks' log-histogram of one-step changes (:meth:`start_step_prior`), the
    untrained model is the "last value + one-step-change histogram" predictor (the
    ``nll_floor`` of :mod:`chatemg.generators.scoring.scores`) up to its small random head, so
    training spends its steps on what the context adds instead of rediscovering the shape of a step.

    With ``momentum_reach`` > 0 the row is the previous change (clipped to the reach), one row
    of change logits per previous change: real envelopes move in bursts, so a +5 is likely
    followed by a +5, and a network whose prior ignores the previous change must learn that
    at every value separately (the diagnosis in ``benchmarks/generator_quality.md``: 400 steps
    did not teach it). Started at :func:`~chatemg.generators.scoring.scores.momentum_floor`, the
    untrained model is the momentum floor.
    """

    def _make_readout(self) -> None:
        V = self.config.vocab_size
        self.lm_head = nn.Linear(self.config.n_embd, V, bias=False)
        self.wte.weight = self.lm_head.weight  # weight tying, as nanoGPT and the reference
        if self.config.step_prior:  # changes -(V-1)..V-1, a row per previous change
            self.step_logits = nn.Parameter(torch.zeros(self.prior_rows, 2 * V - 1))

    @property
    def prior_rows(self) -> int:
        """Rows of ``step_logits``: one per previous change -reach..reach, or one."""
        return 2 * self.config.momentum_reach + 1

    def readout(
        self, latent: torch.Tensor, current: torch.Tensor, previous: torch.Tensor
    ) -> torch.Tensor:
        logits = self.lm_head(latent)
        if not self.config.step_prior:
            return logits
        V, reach = self.config.vocab_size, self.config.momentum_reach
        row = (current - previous).clamp_(-reach, reach).add_(reach)
        # window s of the unfolded flat table holds its entries s .. s + V - 1; value v after u
        # in row r needs entry r * (2V - 1) + v - u + V - 1, so window r * (2V - 1) + V - 1 - u
        windows = self.step_logits.view(-1).unfold(0, V, 1)
        return logits.add_(windows[row * (2 * V - 1) + V - 1 - current])

    @torch.no_grad()
    def start_step_prior(self, log_probs: torch.Tensor) -> None:
        """Set ``step_logits`` to ``log_probs`` (:attr:`prior_rows`, 2 * vocab - 1): log
        p(change) for changes ``-(vocab - 1) .. vocab - 1`` after each previous change, or
        (2 * vocab - 1,), the same for every previous change
        (:func:`chatemg.generators.scoring.scores.step_change_log_probs`, the rows of
        :func:`~chatemg.generators.scoring.scores.momentum_floor` but its last)."""
        if not self.config.step_prior:
            raise ValueError("start_step_prior() needs a model with step_prior=True")
        shape = tuple(self.step_logits.shape)
        if log_probs.dim() == 2 and tuple(log_probs.shape) != shape:
            raise ValueError(f"need {shape} log-probabilities, got {tuple(log_probs.shape)}")
        self.step_logits.copy_(log_probs.expand_as(self.step_logits))

    @property
    def n_outputs(self) -> int:
        return self.config.vocab_size

    def forward(
        self,
        idx: torch.Tensor,
        targets: torch.Tensor | None = None,
        intent: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor | None]:
        """Logits (B, T, vocab) for the next channel-0 value at every step; loss if targets.

        ``targets`` (B, T) holds channel 0 shifted by one step; the loss is the cross-entropy
        averaged over all B * T positions. ``intent`` (B,): see :meth:`features`.
        """
        latent = self.head(self.features(idx, intent))
        logits = self.readout(latent, idx[:, :, 0], previous_values(idx[:, :, 0]))  # (B, T, V)
        if targets is None:
            return logits, None
        loss = F.cross_entropy(logits.view(-1, logits.size(-1)), targets.reshape(-1))
        return logits, loss

    def next_logits(self, idx: torch.Tensor) -> torch.Tensor:
        """Logits (B, vocab) at the last step only: generation needs no more (as the reference)."""
        return super().next_output(idx)

    def next_output(self, idx: torch.Tensor) -> torch.Tensor:
        return self.next_logits(idx)  # so a subclass overriding next_logits steers the sampler
