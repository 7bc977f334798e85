"""A conditional flow-matching window generator: a second generator family beside ChatEMG.

In the manner of EMGFlow (Jiang, Dai & Han 2026, arXiv 2604.13685: conditional flow matching
with ODE sampling for sEMG), but prompted as ChatEMG is (docs/method.md section 3): the
window's first ``P`` steps are given and kept, the other ``L - P`` steps are drawn together,
all 8 channels at once, by integrating a learned velocity field from noise. One model per
intent, like ChatEMG; trained with the project's Lightning recipe
(:func:`~chatemg.generators.networks.training.train_generator`: the split by chunk, the channel
rotations, AdamW with warmup and cosine decay, early stopping on the validation loss).

**Data space** (``FlowConfig.space``). By default (``"changes"``) a window's continuation is
its one-step changes, the first one from the prompt's last step, divided by a scale:
``y_k = (v[P + k] - v[P + k - 1]) / scale``, ``scale`` the root mean square of those changes
over the training chunks' windows (:func:`continuation_scale`, set before training and stored
with the weights); a sample is put back together by summing its changes onto the last prompt
value. The untrained model (velocity 0) thus draws Gaussian changes of the real changes'
size: a random walk from the prompt's end, the trivial generator the benchmark already holds
(``generator=random_walk``), and training spends its steps on what the prompt and the
continuation's own course add (reversion, bursts, cross-channel correlation). The squared
error then weighs every step's change alike, so a few integration steps keep the step size.
``"offsets"`` is the alternative: ``y = (v[P:] - v[P - 1]) / scale``, the continuation's
offsets from the prompt's last step in units of their RMS, whose loss weighs the slow drift
and barely the steps: on simulated close chunks after 200 training steps its samples moved
28 values a step where real ones move 3 (the changes' space: 5).

**Network** (:class:`FlowEMG`): a small bidirectional transformer over patches of ``patch``
steps x 8 channels. Prompt tokens are cut backwards from the prompt's end (the earliest one
zero-padded, a mask feature saying which steps are real), continuation tokens forwards from
it; each side has a learned position embedding counted from that boundary, so any prompt and
window length up to ``block_size`` fit. A prompt token carries each step's level
``v / 999 * 2 - 1``, the step in the data space (its change, or its offset from the last prompt
value, over ``scale``) and the mask; a continuation token its noisy ``y_t`` and the mask.
Prompt tokens attend only to each other and never see the flow time, so their keys and values
are computed once per prompt (:meth:`FlowEMG.encode`) and read by every integration step and
every completion of that prompt; continuation tokens attend to the prompt's tokens and to each
other, their layer norms modulated by the flow time (adaptive layer norm, shift and scale from
a sinusoidal embedding of ``t``, zero-initialised like the output layer, so the untrained
velocity is 0).

**Loss** (rectified flow, conditional flow matching with straight paths): ``x0 ~ N(0, I)``,
``x1 = y``, ``t ~ U(0, 1)``, ``x_t = (1 - t) x0 + t x1``; the network predicts the velocity
``x1 - x0`` from ``(x_t, t, prompt)`` and the loss is the mean squared error over every
continuation step and channel. In evaluation mode ``t`` and ``x0`` come from a fixed seed, so
every validation of a run scores the same draws on the same windows.

**Sampler** (:func:`sample_flow`): ``y`` starts at standard normal noise (one draw per window,
step and channel, up front from the caller's generator) and is integrated from ``t = 0`` to
``1`` in ``steps`` fixed steps, Euler (one velocity per step) or midpoint (two); then back in
envelope values (``v[P - 1] + scale * cumsum(y)``, or ``+ scale * y`` for offsets), rounded and
clipped to ``0..999``, and the prompt is put back in front unchanged. :class:`FlowGenerator`
puts it behind the benchmark's generator interface; ``conf/generator/flow.yaml`` is its config.
It has no likelihood of the envelope's integers
(:meth:`~chatemg.generators.interface.IntentGenerator.nll` is None).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any, Literal

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from chatemg.generators.chatemg import NetworkGenerator
from chatemg.generators.networks.recipe import TrainConfig
from chatemg.paper import PROMPT_LENGTH, WINDOW_LENGTH
from chatemg.recording import N_CHANNELS, VALUE_MAX

Solver = Literal["euler", "midpoint"]
SOLVERS: tuple[str, ...] = ("euler", "midpoint")
Space = Literal["changes", "offsets"]
SPACES: tuple[str, ...] = ("changes", "offsets")


@dataclass(frozen=True)
class FlowConfig:
    """The flow network's shape and the prompt it learns to complete.

    ``block_size``: the longest window (prompt and continuation) it completes, the job's
    ``window.length``; ``prompt_length``: the prompt of its training windows, the job's
    ``prompt_length`` (the sampler takes any shorter window split, but the network has learnt
    this one); ``patch``: steps per token.
    """

    block_size: int = WINDOW_LENGTH
    prompt_length: int = PROMPT_LENGTH
    patch: int = 8
    n_layer: int = 4
    n_head: int = 4
    n_embd: int = 128
    dropout: float = 0.0
    time_frequencies: int = 32  # sinusoids of the flow time, before its MLP
    # the flow's data space (module doc): one-step changes, or offsets from the last prompt step
    space: Space = "changes"

    def __post_init__(self) -> None:
        if not 0 < self.prompt_length < self.block_size:
            raise ValueError(
                f"prompt_length {self.prompt_length} must lie between 1 and block_size"
                f" {self.block_size} (exclusive)"
            )
        if self.patch < 1 or self.n_layer < 1 or self.time_frequencies < 1:
            raise ValueError("patch, n_layer and time_frequencies must be >= 1")
        if self.n_embd % self.n_head:
            raise ValueError(f"n_embd {self.n_embd} is not a multiple of n_head {self.n_head}")
        if self.space not in SPACES:
            raise ValueError(f"space must be one of {SPACES}, got {self.space!r}")

    @property
    def n_tokens(self) -> int:
        """Tokens per side of the prompt's end at most: ``ceil(block_size / patch)``."""
        return -(-self.block_size // self.patch)


@dataclass
class PromptMemory:
    """What :meth:`FlowEMG.encode` keeps of prompts: per block the prompt tokens' keys and
    values (B, n_head, T_p, head size), and the prompts' last steps (B, 8) in envelope values."""

    keys_values: list[tuple[torch.Tensor, torch.Tensor]]
    last: torch.Tensor

    def repeat(self, n: int) -> PromptMemory:
        """Each prompt's memory ``n`` times in a row (prompt-major), for ``n`` completions."""
        if n == 1:
            return self
        kv = [(k.repeat_interleave(n, 0), v.repeat_interleave(n, 0)) for k, v in self.keys_values]
        return PromptMemory(kv, self.last.repeat_interleave(n, 0))


class FlowBlock(nn.Module):
    """A pre-LayerNorm transformer block with two paths: :meth:`encode` for prompt tokens
    (self-attention among them), :meth:`denoise` for continuation tokens (attention over the
    prompt's keys and values and their own, layer norms modulated by the flow time)."""

    def __init__(self, config: FlowConfig) -> None:
        super().__init__()
        d = config.n_embd
        self.n_head = config.n_head
        self.ln_1 = nn.LayerNorm(d)
        self.c_attn = nn.Linear(d, 3 * d)
        self.c_proj = nn.Linear(d, d)
        self.ln_2 = nn.LayerNorm(d)
        self.mlp = nn.Sequential(
            nn.Linear(d, 4 * d), nn.GELU(), nn.Linear(4 * d, d), nn.Dropout(config.dropout)
        )
        self.dropout = nn.Dropout(config.dropout)
        # shift and scale of both layer norms from the time embedding; zero: no modulation
        self.modulation = nn.Linear(d, 4 * d)
        nn.init.zeros_(self.modulation.weight)
        nn.init.zeros_(self.modulation.bias)

    def _heads(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        B, T, C = x.shape
        q, k, v = self.c_attn(x).split(C, dim=2)
        return tuple(z.view(B, T, self.n_head, C // self.n_head).transpose(1, 2) for z in (q, k, v))

    def _attend(self, q: torch.Tensor, k: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
        B, _, T, _ = q.shape
        y = F.scaled_dot_product_attention(q, k, v)  # (B, nh, T, hs), no mask: bidirectional
        return self.dropout(self.c_proj(y.transpose(1, 2).reshape(B, T, -1)))

    def encode(self, h: torch.Tensor) -> tuple[torch.Tensor, tuple[torch.Tensor, torch.Tensor]]:
        """Prompt tokens (B, T_p, d) -> the block's output and their keys and values."""
        q, k, v = self._heads(self.ln_1(h))
        h = h + self._attend(q, k, v)
        return h + self.mlp(self.ln_2(h)), (k, v)

    def denoise(
        self, h: torch.Tensor, memory: tuple[torch.Tensor, torch.Tensor], time: torch.Tensor
    ) -> torch.Tensor:
        """Continuation tokens (B, T_c, d) with the prompt's keys and values and the time
        embedding (B, d) -> the block's output."""
        shift_1, scale_1, shift_2, scale_2 = self.modulation(time)[:, None].chunk(4, dim=-1)
        q, k, v = self._heads(self.ln_1(h) * (1 + scale_1) + shift_1)
        k, v = torch.cat((memory[0], k), dim=2), torch.cat((memory[1], v), dim=2)
        h = h + self._attend(q, k, v)
        return h + self.mlp(self.ln_2(h) * (1 + scale_2) + shift_2)


def time_embedding(t: torch.Tensor, frequencies: int) -> torch.Tensor:
    """Flow times (B,) in [0, 1] -> sinusoids (B, 2 * frequencies), periods 1 / (1000 t) to 1e4
    as a diffusion model's step embedding."""
    exponents = torch.arange(frequencies, device=t.device) / frequencies
    freqs = torch.exp(-math.log(10_000.0) * exponents)
    angles = 1000.0 * t[:, None].float() * freqs[None]
    return torch.cat((angles.cos(), angles.sin()), dim=1)


class FlowEMG(nn.Module):
    """The velocity field ``v(y_t, t | prompt)`` of a window's continuation (module doc)."""

    def __init__(self, config: FlowConfig) -> None:
        super().__init__()
        self.config = config
        d, p, c = config.n_embd, config.patch, N_CHANNELS
        self.prompt_in = nn.Linear(p * (2 * c + 1), d)  # level, data-space step, mask per step
        self.noisy_in = nn.Linear(p * (c + 1), d)  # y_t, mask per step
        self.prompt_pos = nn.Embedding(config.n_tokens, d)  # counted back from the prompt's end
        self.noisy_pos = nn.Embedding(config.n_tokens, d)  # counted on from it
        self.time_mlp = nn.Sequential(
            nn.Linear(2 * config.time_frequencies, d), nn.SiLU(), nn.Linear(d, d), nn.SiLU()
        )
        self.blocks = nn.ModuleList(FlowBlock(config) for _ in range(config.n_layer))
        self.ln_f = nn.LayerNorm(d)
        self.head = nn.Linear(d, p * c)
        nn.init.zeros_(self.head.weight)  # the untrained velocity is 0
        nn.init.zeros_(self.head.bias)
        # envelope values per unit of the flow's data space (set from data: continuation_scale)
        self.register_buffer("scale", torch.tensor(50.0))

    def num_params(self) -> int:
        return sum(p.numel() for p in self.parameters())

    def param_groups(self, weight_decay: float) -> list[dict[str, Any]]:
        """AdamW groups: decay the >= 2-D weights (matmuls, embeddings), not biases and norms."""
        params = [p for p in self.parameters() if p.requires_grad]
        return [
            {"params": [p for p in params if p.dim() >= 2], "weight_decay": weight_decay},
            {"params": [p for p in params if p.dim() < 2], "weight_decay": 0.0},
        ]

    def _patches(self, x: torch.Tensor, front: bool) -> torch.Tensor:
        """Steps (B, S, F) -> tokens (B, ceil(S / patch), patch * (F + 1)), each step with a
        mask feature (1 real, 0 padding); padding at the front (a prompt, cut back from its
        end) or the back (a continuation)."""
        B, S, _ = x.shape
        p = self.config.patch
        pad = -S % p
        x = torch.cat((x, torch.ones_like(x[..., :1])), dim=2)
        x = F.pad(x, (0, 0, pad, 0) if front else (0, 0, 0, pad))  # zeros: mask 0
        return x.reshape(B, (S + pad) // p, -1)

    def encode(self, prompts: torch.Tensor) -> PromptMemory:
        """Prompts (B, P, 8) of envelope values -> their :class:`PromptMemory`."""
        values = prompts.to(self.scale.dtype)
        last = values[:, -1]
        level = values / VALUE_MAX * 2 - 1
        if self.config.space == "changes":  # each step's change (the first one's: 0)
            relative = torch.diff(values, dim=1, prepend=values[:, :1]) / self.scale
        else:
            relative = (values - last[:, None]) / self.scale
        tokens = self._patches(torch.cat((level, relative), dim=2), front=True)
        T = tokens.shape[1]
        if self.config.n_tokens < T:
            raise ValueError(f"a prompt of {prompts.shape[1]} steps exceeds block_size")
        positions = torch.arange(T - 1, -1, -1, device=prompts.device)  # 0 at the prompt's end
        h = self.prompt_in(tokens) + self.prompt_pos(positions)
        keys_values = []
        for block in self.blocks:
            h, kv = block.encode(h)
            keys_values.append(kv)
        return PromptMemory(keys_values, last)

    def velocity(self, y: torch.Tensor, t: torch.Tensor, memory: PromptMemory) -> torch.Tensor:
        """The velocity (B, S, 8) at ``y`` (B, S, 8) and flow times ``t`` (B,)."""
        B, S, c = y.shape
        tokens = self._patches(y, front=False)
        T = tokens.shape[1]
        if self.config.n_tokens < T:
            raise ValueError(f"a continuation of {S} steps exceeds block_size")
        h = self.noisy_in(tokens) + self.noisy_pos(torch.arange(T, device=y.device))
        time = self.time_mlp(time_embedding(t, self.config.time_frequencies))
        for block, kv in zip(self.blocks, memory.keys_values, strict=True):
            h = block.denoise(h, kv, time)
        out = self.head(self.ln_f(h)).reshape(B, T * self.config.patch, c)
        return out[:, :S]

    def forward(
        self, idx: torch.Tensor, targets: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Windows (B, L, 8) of envelope values -> the predicted velocity of their
        continuations after ``config.prompt_length`` steps, and the flow-matching loss.

        ``targets`` (the next-value targets the training windows come with,
        :class:`~chatemg.generators.networks.training.ChunkWindows`) are not read: the window is
        the target. Noise and times come from torch's RNG in training, from a fixed seed in
        evaluation (module doc)."""
        del targets
        P = self.config.prompt_length
        memory = self.encode(idx[:, :P])
        x1 = self.to_flow(idx[:, P:], memory.last)
        rng = None if self.training else torch.Generator(device=idx.device).manual_seed(0)
        t = torch.rand(x1.shape[0], generator=rng, device=idx.device, dtype=x1.dtype)
        x0 = torch.randn(x1.shape, generator=rng, device=idx.device, dtype=x1.dtype)
        xt = (1 - t[:, None, None]) * x0 + t[:, None, None] * x1
        predicted = self.velocity(xt, t, memory)
        return predicted, F.mse_loss(predicted, x1 - x0)

    def to_flow(self, values: torch.Tensor, last: torch.Tensor) -> torch.Tensor:
        """Continuation values (B, S, 8) -> the flow's data space, given the prompts' last
        steps (B, 8)."""
        values = values.to(self.scale.dtype)
        if self.config.space == "changes":
            return torch.diff(values, dim=1, prepend=last[:, None]) / self.scale
        return (values - last[:, None]) / self.scale

    def to_values(self, y: torch.Tensor, last: torch.Tensor) -> torch.Tensor:
        """The flow's data space -> envelope integers ``0..999`` (int64), rounded and clipped."""
        relative = self.scale * (y.cumsum(dim=1) if self.config.space == "changes" else y)
        return (last[:, None] + relative).round().clamp(0, VALUE_MAX).long()

    @torch.no_grad()
    def integrate(
        self, noise: torch.Tensor, memory: PromptMemory, steps: int, solver: Solver
    ) -> torch.Tensor:
        """``noise`` (B, S, 8) carried from ``t = 0`` to ``1`` in ``steps`` fixed steps."""
        y, h = noise, 1.0 / steps
        for i in range(steps):
            t = torch.full((y.shape[0],), i * h, device=y.device, dtype=y.dtype)
            v = self.velocity(y, t, memory)
            if solver == "midpoint":
                v = self.velocity(y + 0.5 * h * v, t + 0.5 * h, memory)
            y = y + h * v
        return y


def continuation_scale(
    chunks: Sequence[np.ndarray],
    prompt_length: int,
    length: int,
    space: Space = "changes",
    stride: int = 8,
) -> float:
    """Envelope values per unit of the flow's data space: the root mean square, over the
    chunks' windows of ``length`` steps (starts ``stride`` apart), every continuation step and
    channel, of the one-step change ``v[P + k] - v[P + k - 1]`` (``space="changes"``) or of
    the offset ``v[P + k] - v[P - 1]`` (``"offsets"``); at least 1, and 50 where no chunk holds
    a window."""
    total, count = 0.0, 0
    for chunk in chunks:
        values = np.asarray(chunk, dtype=np.float64)
        starts = np.arange(0, len(values) - length + 1, stride)
        if not len(starts):
            continue
        steps = starts[:, None] + np.arange(prompt_length - 1, length)  # (W, 1 + S)
        windows = values[steps]  # (W, 1 + S, 8)
        if space == "changes":
            relative = np.diff(windows, axis=1)
        else:
            relative = windows[:, 1:] - windows[:, :1]
        total += float(np.square(relative).sum())
        count += relative.size
    return max(1.0, math.sqrt(total / count)) if count else 50.0


def sample_flow(
    network: FlowEMG,
    prompts: torch.Tensor,
    length: int,
    *,
    steps: int,
    solver: Solver = "midpoint",
    generator: torch.Generator | None = None,
    n_per_prompt: int = 1,
    max_batch: int = 512,
) -> torch.Tensor:
    """Complete ``prompts`` (N, P, 8) ``n_per_prompt`` times each to (N * n_per_prompt,
    length, 8) int64 windows, prompt-major, the prompts kept exactly.

    The noise is drawn up front (on the CPU, from ``generator``), so how the windows are cut
    into batches of ``max_batch`` does not change which noise a window gets; each prompt is
    encoded once for all its completions.
    """
    N, P, c = prompts.shape
    if not 0 < P < length <= network.config.block_size:
        raise ValueError(
            f"prompt length {P} and window length {length} must satisfy 0 < P < length <="
            f" block_size {network.config.block_size}"
        )
    if steps < 1 or solver not in SOLVERS:
        raise ValueError(f"steps must be >= 1 and solver one of {SOLVERS}; got {steps}, {solver}")
    device, dtype = prompts.device, network.scale.dtype
    noise = torch.randn((N * n_per_prompt, length - P, c), generator=generator, dtype=dtype)
    per_batch = max(1, max_batch // n_per_prompt)
    was_training = network.training
    network.eval()
    out = []
    try:
        with torch.no_grad():
            for start in range(0, N, per_batch):
                part = prompts[start : start + per_batch]
                memory = network.encode(part).repeat(n_per_prompt)
                rows = noise[start * n_per_prompt : (start + len(part)) * n_per_prompt]
                y = network.integrate(rows.to(device), memory, steps, solver)
                kept = part.long().repeat_interleave(n_per_prompt, dim=0)
                out.append(torch.cat((kept, network.to_values(y, memory.last)), dim=1))
    finally:
        network.train(was_training)
    return torch.cat(out)


@dataclass
class FlowGenerator(NetworkGenerator):
    """One intent's flow-matching model with its training and sampling settings.

    ``steps`` and ``solver`` are the sampler's (module doc; ``steps`` midpoint steps cost
    ``2 * steps`` velocities); ``max_batch`` bounds the windows integrated at once;
    ``snapshot`` a step of ``train.snapshot_steps`` whose raw weights this generator is (a
    dose-response point), None the run's best weights.
    """

    model: FlowConfig = field(default_factory=FlowConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    steps: int = 4
    solver: Solver = "midpoint"
    max_batch: int = 512
    completions_per_prompt: int = 16
    device: str = "cpu"
    snapshot: int | None = None

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.steps < 1 or self.solver not in SOLVERS:
            raise ValueError(
                f"steps must be >= 1 and solver one of {SOLVERS}; got {self.steps}, {self.solver}"
            )

    def _build(self) -> FlowEMG:
        return FlowEMG(self.model)

    def _after_training(self, chunks: Sequence[np.ndarray], seed: int) -> None:
        """The result without the step-change floor: that is a next-value cross-entropy
        (nats), this loss a velocity's squared error, and a learning curve drawn against it
        would read as one."""
        self.result = replace(self.result, val_floor=None)

    def _start_from(self, network: nn.Module, chunks: Sequence[np.ndarray]) -> None:
        """The data space's scale from the training chunks (:func:`continuation_scale`)."""
        assert isinstance(network, FlowEMG)
        model = self.model
        scale = continuation_scale(chunks, model.prompt_length, model.block_size, model.space)
        network.scale.fill_(scale)

    def _sample(
        self, prompts: torch.Tensor, length: int, generator: torch.Generator, n_per_prompt: int
    ) -> torch.Tensor:
        return sample_flow(
            self.network, prompts, length, steps=self.steps, solver=self.solver,
            generator=generator, n_per_prompt=n_per_prompt, max_batch=self.max_batch,
        )  # fmt: skip

    def sampling_settings(self) -> dict[str, Any]:
        return {"steps": self.steps, "solver": self.solver}
