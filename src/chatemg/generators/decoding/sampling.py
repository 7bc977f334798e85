"""Completing EMG prompts with a two-branch generator: one sampler, two algorithms.

:func:`sample` is the one entry point. Its reference algorithm (``cached=False``) is the
reference code's and the correctness oracle: for every new step, run the model on the whole
sequence once per channel rotation (rotation ``r`` puts channel ``r`` first and so predicts
it), draw the channels' next values, append them as one step. The default (``cached=True``)
produces the same samples through a key-value cache
(:class:`~chatemg.generators.decoding.decoder.RotationDecoder`): one batched pass over all
rotations, the prompt prefilled once for all of its completions, then one token per row and step.

Both work for any :class:`~chatemg.generators.networks.model.TwoBranchBackbone`; two things are
pluggable. The *final projection* is the model's own ``readout`` (ChatEMG: the tied LM head ->
logits; the variational model: a Linear -> mean and log-variance), used by the reference
algorithm through ``model.next_output`` and by the decoder directly. The *per-step draw* is a
:class:`Draw`: it draws all the randomness of a call up front, one number per (sample, new
step, channel) as one ``(N, steps, n_channels)`` tensor, and turns a row's outputs and its
number into a token. :class:`CategoricalDraw` is ChatEMG's (inverse-CDF sampling of the
temperature-scaled, top-k-truncated distribution the reference samples with
``torch.multinomial``, from uniforms); the variational model's
:class:`~chatemg.generators.variational.GaussianDraw` lives with that model. So given the same
``torch.Generator`` both algorithms' outputs are identical wherever the model's outputs agree,
and a sample does not depend on how the batch is chunked or on which other prompts are in it.

The cache has two decoding steps, picked by ``compile`` (``generator.compile``): the eager one
(``off``, the default) and a static-shape one
(:mod:`~chatemg.generators.decoding.static_decoder`), run by the engine the mode names, asked
once per call (:mod:`~chatemg.generators.decoding.engines`). Their outputs agree up to float
rounding, so their samples differ only where a draw is a near-tie.
"""

from __future__ import annotations

import math
import os
from abc import ABC, abstractmethod
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass
from functools import cache, partial

import numpy as np
import torch

from chatemg.generators.decoding import engines, static_decoder
from chatemg.generators.decoding.cost import kv_bytes_per_position
from chatemg.generators.decoding.decoder import RotationDecoder
from chatemg.generators.decoding.engines import CompileMode, Engine, Step
from chatemg.generators.networks.channels import rotate_channels
from chatemg.generators.networks.model import ChatEMGConfig, TwoBranchBackbone

Samples = torch.Tensor | tuple[torch.Tensor, torch.Tensor]


@cache
def _row_pool(workers: int) -> ThreadPoolExecutor:
    """Threads for numpy's per-row selection, which releases the GIL."""
    return ThreadPoolExecutor(max_workers=workers, thread_name_prefix="kth_largest")


# a forked child inherits the pool but not its threads: work handed to it would wait forever
os.register_at_fork(after_in_child=_row_pool.cache_clear)


def _kth_of_rows(rows: np.ndarray, k: int) -> np.ndarray:
    return np.partition(rows, -k, axis=-1)[:, -k, None]


def kth_largest(x: torch.Tensor, k: int) -> torch.Tensor:
    """The ``k``-th largest value of each row of ``x`` (R, V), as (R, 1).

    On CPU ``torch.topk`` costs more per row than a cached decoding step spends on everything
    else; numpy's introselect gives the same value faster, and splitting the rows over torch's
    intra-op threads (numpy lets go of the GIL) faster still (benchmarks/generation.md).
    """
    if x.device.type != "cpu":
        return torch.topk(x, k, dim=-1, sorted=False).values.amin(dim=-1, keepdim=True)
    rows = x.numpy()
    workers = min(torch.get_num_threads(), len(rows) // 64)
    if workers < 2:
        return torch.from_numpy(_kth_of_rows(rows, k))
    parts = _row_pool(workers).map(partial(_kth_of_rows, k=k), np.array_split(rows, workers))
    return torch.from_numpy(np.concatenate(list(parts)))


def sample_next(
    logits: torch.Tensor,
    uniforms: torch.Tensor,
    temperature: float = 0.8,
    top_k: int | None = 200,
) -> torch.Tensor:
    """Tokens (R,) from logits (R, V), one uniform in [0, 1) per row (R,).

    Keeps the ``top_k`` largest logits (ties at the k-th kept, as the reference), softmax at
    ``temperature``, then the token whose CDF interval holds the uniform. The CDF runs in
    vocabulary order, not sorted order, so logits that differ by float rounding give the same
    token except when a uniform falls within rounding distance of an interval's edge.

    The CDF is the running sum of ``exp(logit - max)`` times a 0/1 keep factor, scaled to
    its total by the uniform: the softmax's division is not needed, and the keep factor is
    float arithmetic (``sign``), which on CPU costs far less than a boolean mask's compare and
    fill over the (R, V) logits (benchmarks/generation.md).
    """
    x = logits / temperature
    weights = x - x.amax(dim=-1, keepdim=True)
    if top_k is not None and top_k < x.size(-1):
        keep = x.sub_(kth_largest(x, top_k)).sign_().add_(1).clamp_(max=1)  # 1 where >= k-th
        weights = weights.exp_().mul_(keep)
    else:
        weights = weights.exp_()
    cdf = weights.cumsum_(dim=-1)  # (R, V), unnormalised
    tokens = torch.searchsorted(cdf, uniforms[:, None] * cdf[:, -1:], right=True)[:, 0]
    return tokens.clamp_(max=x.size(-1) - 1)


class Draw(ABC):
    """The per-step draw: a model's outputs and one random number per row -> tokens."""

    def noise(
        self,
        n: int,
        steps: int,
        n_channels: int,
        generator: torch.Generator | None,
        device: torch.device,
    ) -> torch.Tensor:
        """All the randomness of a sampling call, (n, steps, n_channels), on ``device``; drawn
        on the generator's device so a CPU generator gives the same draws on any device."""
        where = generator.device if generator is not None else torch.device("cpu")
        return self.random((n, steps, n_channels), generator, where).to(device)

    @abstractmethod
    def random(
        self, shape: tuple[int, ...], generator: torch.Generator | None, device: torch.device
    ) -> torch.Tensor:
        """Independent numbers of ``shape`` from the draw's distribution, on ``device``."""

    @abstractmethod
    def __call__(self, outputs: torch.Tensor, noise: torch.Tensor) -> torch.Tensor:
        """Tokens (R,) int64 from the model's outputs (R, n_outputs) and noise (R,)."""


@dataclass(frozen=True)
class CategoricalDraw(Draw):
    """ChatEMG's draw: :func:`sample_next` from logits, one uniform per row."""

    temperature: float = 0.8
    top_k: int | None = 200

    def __post_init__(self) -> None:
        if self.temperature <= 0:
            raise ValueError(f"temperature must be > 0, got {self.temperature}")

    def random(
        self, shape: tuple[int, ...], generator: torch.Generator | None, device: torch.device
    ) -> torch.Tensor:
        return torch.rand(shape, generator=generator, device=device)  # uniforms in [0, 1)

    def __call__(self, outputs: torch.Tensor, noise: torch.Tensor) -> torch.Tensor:
        return sample_next(outputs, noise, self.temperature, self.top_k)


def _checked(
    model: TwoBranchBackbone, prompts: torch.Tensor, length: int, n_per_prompt: int
) -> torch.Tensor:
    """The prompts on the model's device, after checking every argument the samplers share."""
    config = model.config
    if prompts.dim() != 3 or prompts.size(-1) != config.n_channels or prompts.size(1) < 1:
        raise ValueError(f"prompts must be (N, P >= 1, {config.n_channels}), got {prompts.shape}")
    if prompts.is_floating_point() or prompts.min() < 0 or prompts.max() >= config.vocab_size:
        raise ValueError(f"prompts must hold integer tokens in 0..{config.vocab_size - 1}")
    if not prompts.size(1) < length <= config.block_size:
        raise ValueError(
            f"need prompt length ({prompts.size(1)}) < length ({length}) <= block_size "
            f"({config.block_size})"
        )
    if n_per_prompt < 1:
        raise ValueError(f"n_per_prompt must be >= 1, got {n_per_prompt}")
    return prompts.to(device=model.wte.weight.device, dtype=torch.long)


@contextmanager
def _eval_mode(model: TwoBranchBackbone) -> Iterator[None]:
    """Dropout off while sampling; the model's training flag restored afterwards."""
    was_training = model.training
    model.eval()
    try:
        yield
    finally:
        model.train(was_training)


@torch.inference_mode()
def _sample_naive(
    model: TwoBranchBackbone,
    prompts: torch.Tensor,
    length: int,
    draw: Draw,
    generator: torch.Generator | None,
    return_outputs: bool,
    n_per_prompt: int,
    forced: torch.Tensor | None,
) -> Samples:
    """:func:`sample`'s reference algorithm: the whole sequence, every rotation, every step."""
    prompts = _checked(model, prompts, length, n_per_prompt)
    N, P, n = prompts.shape
    total, steps = N * n_per_prompt, length - P
    if forced is not None and forced.shape != (total, length, n):
        raise ValueError(f"forced tokens must have shape {(total, length, n)}, got {forced.shape}")
    noise = draw.noise(total, steps, n, generator, prompts.device)
    out = torch.empty((total, length, n), dtype=torch.long, device=prompts.device)
    out[:, :P] = prompts.repeat_interleave(n_per_prompt, dim=0)
    history = out if forced is None else forced
    all_outputs = []
    with _eval_mode(model):
        for s in range(steps):
            seq = history[:, : P + s]
            rotations = [model.next_output(rotate_channels(seq, r)) for r in range(n)]
            outputs = torch.stack(rotations, dim=1)  # (total, n, n_outputs)
            tokens = draw(outputs.view(total * n, -1), noise[:, s].reshape(-1))
            out[:, P + s] = tokens.view(total, n)
            if return_outputs:
                all_outputs.append(outputs)
    return (out, torch.stack(all_outputs, dim=1)) if return_outputs else out


def memory_budget(device: torch.device, cap: int) -> int:
    """Bytes a sampling call may hold at once: ``cap``, or less where the device has less
    free: half the free GPU memory, a quarter of the free physical memory on CPU (shared
    machines: other processes may want the rest)."""
    if device.type == "cuda":
        free = torch.cuda.mem_get_info(device)[0] // 2
    else:
        free = os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE") // 4
    return max(1, min(cap, free))


@dataclass(frozen=True)
class ChunkPlan:
    """Chunks of a sampling call: ``prompts`` prompts with ``completions`` completions each
    decoded at once; more than one prompt only when all of a prompt's completions fit."""

    prompts: int
    completions: int

    @classmethod
    def fit(
        cls,
        config: ChatEMGConfig,
        prompt_length: int,
        length: int,
        n_prompts: int,
        n_per_prompt: int,
        n_outputs: int,
        budget: int,
        max_batch: int | None = None,
    ) -> ChunkPlan:
        """The fewest, evenly sized chunks whose caches and per-step activations fit in
        ``budget`` bytes (at least one completion of one prompt) and that hold at most
        ``max_batch`` samples each."""
        pos = kv_bytes_per_position(config)
        n, nh = config.n_channels, config.n_head
        per_prompt = prompt_length * pos + 2 * n * prompt_length * 8 * config.n_embd * 4
        per_completion = (length - 1 - prompt_length) * pos + 4 * (
            3 * 2 * n * nh * length + 4 * n * n_outputs + 2 * n * 12 * config.n_embd
        )
        limit = math.inf if max_batch is None else max_batch
        whole = per_prompt + n_per_prompt * per_completion
        if whole <= budget and n_per_prompt <= limit:
            prompts = int(max(1, min(budget // whole, limit // n_per_prompt, n_prompts)))
            return cls(_even(n_prompts, prompts), n_per_prompt)
        fits = (budget - per_prompt) // per_completion
        return cls(1, _even(n_per_prompt, int(max(1, min(fits, limit, n_per_prompt)))))


def _even(total: int, most: int) -> int:
    """The size of the fewest equal-as-can-be parts of ``total`` of at most ``most`` each."""
    parts = -(-total // most)
    return -(-total // parts)


def _complete(
    step: Step,
    prefix: torch.Tensor,
    suffix: torch.Tensor,
    first_outputs: torch.Tensor,
    out: torch.Tensor,
    noise: torch.Tensor,
    outputs_out: torch.Tensor | None,
    draw: Draw,
) -> None:
    """Decode p * m samples into ``out`` (p * m, length, n), prompt-major, whose p prompts
    are in ``prefix``; ``first_outputs`` (p * n, K) is the prefill's prediction of the first
    new step, shared by each prompt's m completions."""
    S, length, n = out.shape
    p, P = prefix.size(3), prefix.size(-2)
    m = S // p
    outputs = first_outputs.view(p, 1, -1).expand(p, m, -1).reshape(S * n, -1)  # (S * n, K)
    for s in range(length - P):
        if s > 0:
            t = P + s - 1
            current, previous = out[:, t].view(p, m, n), out[:, t - 1].view(p, m, n)
            outputs = step(current, previous, t, prefix, suffix)  # (S * n, K)
        if outputs_out is not None:
            outputs_out[:, s] = outputs.view(S, n, -1)
        tokens = draw(outputs, noise[:, s].reshape(-1))
        out[:, P + s] = tokens.view(S, n)


def _decode(
    model: TwoBranchBackbone,
    prompts: torch.Tensor,
    length: int,
    noise: torch.Tensor,
    draw: Draw,
    n_per_prompt: int,
    plan: ChunkPlan,
    return_outputs: bool,
    engine: Engine | None,
) -> tuple[torch.Tensor, torch.Tensor | None]:
    """The samples (N * n_per_prompt, length, n) of :func:`_sample_cached`, and the outputs
    they were drawn from where asked, decoded chunk by chunk as ``plan`` has it; ``engine``:
    by the static step it makes, into caches that the static step needs zeroed (None: eager)."""
    N, P, n = prompts.shape
    total, steps = N * n_per_prompt, length - P
    out = torch.empty((total, length, n), dtype=torch.long, device=prompts.device)
    out[:, :P] = prompts.repeat_interleave(n_per_prompt, dim=0)
    outputs_out = None
    if return_outputs:
        shape, dtype = (total, steps, n, model.n_outputs), model.wte.weight.dtype
        outputs_out = torch.empty(shape, dtype=dtype, device=prompts.device)

    with _eval_mode(model):
        decoder = RotationDecoder(model)
        new_suffix = decoder.new_suffix
        step: Step = decoder.step
        if engine is not None:
            new_suffix = partial(static_decoder.new_static_suffix, decoder)
            step = engine.make_step(model, decoder, length)
        prefix_storage = decoder.new_prefix(plan.prompts, P)  # reused by every chunk
        suffix_storage = decoder.new_suffix(plan.prompts, plan.completions, length - 1 - P)
        for i in range(0, N, plan.prompts):
            group = prompts[i : i + plan.prompts]  # (p, P, n)
            p = group.size(0)
            prefix = decoder.new_prefix(p, P, prefix_storage)
            first_outputs = decoder.prefill(group, prefix)  # (p * n, K)
            for j in range(0, n_per_prompt, plan.completions):
                m = min(plan.completions, n_per_prompt - j)
                suffix = new_suffix(p, m, length - 1 - P, suffix_storage)
                rows = slice(i * n_per_prompt + j, i * n_per_prompt + j + p * m)
                chunk_outputs = outputs_out[rows] if outputs_out is not None else None
                _complete(
                    step, prefix, suffix, first_outputs, out[rows], noise[rows],
                    chunk_outputs, draw,
                )  # fmt: skip
    return out, outputs_out


def _whole_chunks(
    model: TwoBranchBackbone,
    prompts: torch.Tensor,
    length: int,
    noise: torch.Tensor,
    draw: Draw,
    n_per_prompt: int,
    plan: ChunkPlan,
    return_outputs: bool,
    engine: Engine,
) -> tuple[torch.Tensor, torch.Tensor | None]:
    """:func:`_decode` by the static step on ``engine``, every chunk at the plan's shape: a
    last, smaller chunk is padded (copies of the last prompt, more completions, zero noise) and
    the padding dropped afterwards, so a call compiles one graph, not two. Rows are decoded
    independently, so the padding changes no real row's samples."""
    N, n_pad = len(prompts), -(-n_per_prompt // plan.completions) * plan.completions
    N_pad = -(-N // plan.prompts) * plan.prompts
    padded = torch.cat([prompts, prompts[-1:].expand(N_pad - N, -1, -1)])
    padded_noise = noise.new_zeros((N_pad, n_pad, *noise.shape[1:]))
    padded_noise[:N, :n_per_prompt] = noise.view(N, n_per_prompt, *noise.shape[1:])
    out, outputs = _decode(
        model, padded, length, padded_noise.flatten(0, 1), draw, n_pad, plan,
        return_outputs, engine,
    )  # fmt: skip

    def real(x: torch.Tensor) -> torch.Tensor:
        return x.view(N_pad, n_pad, *x.shape[1:])[:N, :n_per_prompt].flatten(0, 1)

    return real(out), real(outputs) if outputs is not None else None


@torch.inference_mode()
def _sample_cached(
    model: TwoBranchBackbone,
    prompts: torch.Tensor,
    length: int,
    draw: Draw,
    generator: torch.Generator | None,
    return_outputs: bool,
    n_per_prompt: int,
    max_batch: int | None,
    max_cache_bytes: int,
    compile: CompileMode,
) -> Samples:
    """:func:`sample`'s default algorithm: the reference's samples through a key-value cache.

    Each prompt is prefilled once and its keys and values stored once for all of its
    completions (shared-prefix attention, :meth:`RotationDecoder.step`). Samples are decoded
    in chunks (:class:`ChunkPlan`) of at most ``max_batch`` samples whose caches and
    activations fit in :func:`memory_budget` (``max_cache_bytes`` at most), by the eager
    step or, where ``compile`` says so (:func:`~chatemg.generators.decoding.engines.
    step_engine`, asked once here), the static one on the engine it names.
    """
    prompts = _checked(model, prompts, length, n_per_prompt)
    N, P, n = prompts.shape
    total, steps = N * n_per_prompt, length - P
    noise = draw.noise(total, steps, n, generator, prompts.device)
    budget = memory_budget(prompts.device, max_cache_bytes)
    plan = ChunkPlan.fit(
        model.config, P, length, N, n_per_prompt, model.n_outputs, budget, max_batch
    )
    args = (model, prompts, length, noise, draw, n_per_prompt, plan, return_outputs)
    engine = engines.step_engine(compile, total * steps, prompts.device)
    if engine is not None:
        out, outputs = _whole_chunks(*args, engine)
    else:
        out, outputs = _decode(*args, engine=None)
    return (out, outputs) if outputs is not None else out


def sample(
    model: TwoBranchBackbone,
    prompts: torch.Tensor,
    length: int,
    draw: Draw,
    *,
    cached: bool = True,
    generator: torch.Generator | None = None,
    return_outputs: bool = False,
    n_per_prompt: int = 1,
    forced: torch.Tensor | None = None,
    max_batch: int | None = None,
    max_cache_bytes: int = 1 << 30,
    compile: CompileMode = "off",
) -> Samples:
    """Complete prompts (N, P, n) to (N * n_per_prompt, length, n) tokens drawn by ``draw``.

    Completions of prompt ``i`` are rows ``i * n_per_prompt ..``; the first P steps of each are
    the prompt. With ``return_outputs`` also returns the model outputs every step was drawn
    from, (N * n_per_prompt, length - P, n, n_outputs), channel ``c`` from rotation ``c``.

    ``cached`` picks the algorithm, not the samples: the key-value cache (the default) and the
    reference recompute (``cached=False``, the oracle) give the same tokens for the same
    ``generator`` wherever the model's outputs agree. Only the cache is chunked (at most
    ``max_batch`` samples per chunk, within ``max_cache_bytes``); only the reference takes
    ``forced`` (N * n_per_prompt, length, n), teacher forcing: every step reads the forced
    tokens instead of the draws before it (the draws are still made and returned), so the
    cache's outputs can be compared on the very same sequences: on near-flat logits float
    rounding decides a near-tie draw either way, and a free run diverges after it.

    ``compile`` (``generator.compile``) picks the cache's step: ``off``, the eager one; an
    engine's name, the static-shape step on that engine, whose outputs equal the eager step's
    up to float rounding, so its samples differ only where a draw is a near-tie; ``auto``, the
    static step compiled for calls large enough to repay the compile (the modes and engines:
    :mod:`chatemg.generators.decoding.engines`). ``off`` never imports the compiler nor an
    engine.
    """
    if not cached:
        return _sample_naive(
            model, prompts, length, draw, generator, return_outputs, n_per_prompt, forced
        )
    if forced is not None:
        raise ValueError("teacher forcing runs the reference algorithm: pass cached=False")
    return _sample_cached(
        model, prompts, length, draw, generator, return_outputs, n_per_prompt,
        max_batch, max_cache_bytes, compile,
    )  # fmt: skip
