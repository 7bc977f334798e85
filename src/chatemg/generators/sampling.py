"""Completing EMG prompts with a ChatEMG generator: the reference algorithm and a fast one.

:func:`sample_naive` is the reference code's algorithm and the correctness oracle: for every
new step, run the model on the whole sequence once per channel rotation (rotation ``r`` puts
channel ``r`` first and so predicts it), sample the channels' next values, append them as one
step. :func:`sample_cached` produces the same samples through a key-value cache
(:class:`~chatemg.generators.decoder.RotationDecoder`): one batched pass over all rotations,
the prompt prefilled once for all of its completions, then one token per row and step.

Both samplers draw their randomness the same way: one uniform number per (sample, new step,
channel), drawn up front as one ``(N, steps, n_channels)`` tensor, turned into a token by
inverse-CDF sampling of the temperature-scaled, top-k-truncated distribution (the distribution
the reference samples with ``torch.multinomial``). So given the same ``torch.Generator`` their
outputs are identical wherever their logits agree, and a sample does not depend on how the
batch is chunked or on which other prompts are in it.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np
import torch

from chatemg.generators.channels import rotate_channels
from chatemg.generators.decoder import RotationDecoder, cache_bytes_per_sample
from chatemg.generators.model import ChatEMG

Samples = torch.Tensor | tuple[torch.Tensor, torch.Tensor]


def kth_largest(x: torch.Tensor, k: int) -> torch.Tensor:
    """The ``k``-th largest value of each row of ``x`` (R, V), as (R, 1).

    On CPU ``torch.topk`` costs ~7 us per row of 1000 at k = 200, more than a cached decoding
    step spends per row on everything else; numpy's introselect gives the same value ~6x faster.
    """
    if x.device.type == "cpu":
        return torch.from_numpy(np.partition(x.numpy(), -k, axis=-1)[:, -k, None])
    return torch.topk(x, k, dim=-1, sorted=False).values.amin(dim=-1, keepdim=True)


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
    """
    logits = logits / temperature
    if top_k is not None and top_k < logits.size(-1):
        logits = logits.masked_fill(logits < kth_largest(logits, top_k), float("-inf"))
    cdf = torch.softmax(logits, dim=-1).cumsum_(dim=-1)  # (R, V)
    target = uniforms[:, None] * cdf[:, -1:]
    tokens = torch.searchsorted(cdf, target, right=True)[:, 0]
    return tokens.clamp_(max=logits.size(-1) - 1)


def _draw_uniforms(
    n: int, steps: int, n_channels: int, generator: torch.Generator | None, device: torch.device
) -> torch.Tensor:
    """All the randomness of a sampling call, (n, steps, n_channels), drawn on the generator's
    device so a CPU generator gives the same draws whatever device the model is on."""
    where = generator.device if generator is not None else torch.device("cpu")
    u = torch.rand((n, steps, n_channels), generator=generator, device=where)
    return u.to(device)


def _checked(
    model: ChatEMG, prompts: torch.Tensor, length: int, temperature: float, n_per_prompt: int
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
    if temperature <= 0:
        raise ValueError(f"temperature must be > 0, got {temperature}")
    if n_per_prompt < 1:
        raise ValueError(f"n_per_prompt must be >= 1, got {n_per_prompt}")
    return prompts.to(device=model.lm_head.weight.device, dtype=torch.long)


@contextmanager
def _eval_mode(model: ChatEMG) -> Iterator[None]:
    """Dropout off while sampling; the model's training flag restored afterwards."""
    was_training = model.training
    model.eval()
    try:
        yield
    finally:
        model.train(was_training)


@torch.inference_mode()
def sample_naive(
    model: ChatEMG,
    prompts: torch.Tensor,
    length: int,
    temperature: float = 0.8,
    top_k: int | None = 200,
    generator: torch.Generator | None = None,
    return_logits: bool = False,
    n_per_prompt: int = 1,
) -> Samples:
    """Complete prompts (N, P, n) to (N * n_per_prompt, length, n) tokens, the reference way.

    Completions of prompt ``i`` are rows ``i * n_per_prompt ..``; the first P steps of each are
    the prompt. With ``return_logits`` also returns the logits every step was sampled from,
    (N * n_per_prompt, length - P, n, vocab), channel ``c`` from rotation ``c``.
    """
    prompts = _checked(model, prompts, length, temperature, n_per_prompt)
    N, P, n = prompts.shape
    total, steps = N * n_per_prompt, length - P
    uniforms = _draw_uniforms(total, steps, n, generator, prompts.device)
    out = torch.empty((total, length, n), dtype=torch.long, device=prompts.device)
    out[:, :P] = prompts.repeat_interleave(n_per_prompt, dim=0)
    all_logits = []
    with _eval_mode(model):
        for s in range(steps):
            seq = out[:, : P + s]
            rotations = [model.next_logits(rotate_channels(seq, r)) for r in range(n)]
            logits = torch.stack(rotations, dim=1)  # (total, n, V)
            tokens = sample_next(
                logits.view(total * n, -1), uniforms[:, s].reshape(-1), temperature, top_k
            )
            out[:, P + s] = tokens.view(total, n)
            if return_logits:
                all_logits.append(logits)
    return (out, torch.stack(all_logits, dim=1)) if return_logits else out


def _complete(
    decoder: RotationDecoder,
    cache: torch.Tensor,
    first_logits: torch.Tensor,
    prompt_length: int,
    out: torch.Tensor,
    uniforms: torch.Tensor,
    logits_out: torch.Tensor | None,
    temperature: float,
    top_k: int | None,
) -> None:
    """Decode S samples into ``out`` (S, length, n), their prompts already in ``cache``.

    ``first_logits`` (p * n, V) is the prefill's prediction of the first new step for p
    prompts, shared by the S / p completions of each prompt (samples prompt-major).
    """
    S, length, n = out.shape
    p = first_logits.size(0) // n
    logits = first_logits.view(p, 1, -1).expand(p, S // p, -1).reshape(S * n, -1)  # (S * n, V)
    for s in range(length - prompt_length):
        if s > 0:
            t = prompt_length + s - 1
            logits = decoder(out[:, t : t + 1], cache, t)  # (S * n, V)
        if logits_out is not None:
            logits_out[:, s] = logits.view(S, n, -1)
        tokens = sample_next(logits, uniforms[:, s].reshape(-1), temperature, top_k)
        out[:, prompt_length + s] = tokens.view(S, n)


@torch.inference_mode()
def sample_cached(
    model: ChatEMG,
    prompts: torch.Tensor,
    length: int,
    temperature: float = 0.8,
    top_k: int | None = 200,
    generator: torch.Generator | None = None,
    return_logits: bool = False,
    n_per_prompt: int = 1,
    max_batch: int | None = None,
    max_cache_bytes: int = 1 << 30,
) -> Samples:
    """:func:`sample_naive`'s samples (same arguments, same draws), through a key-value cache.

    Samples are decoded in chunks of at most ``max_batch`` samples whose caches fit in
    ``max_cache_bytes`` (:func:`cache_bytes_per_sample`; the prompt's prefill activations come
    on top). Prompts are prefilled in groups, once each, however many completions they get.
    """
    prompts = _checked(model, prompts, length, temperature, n_per_prompt)
    N, P, n = prompts.shape
    total, steps, V = N * n_per_prompt, length - P, model.config.vocab_size
    uniforms = _draw_uniforms(total, steps, n, generator, prompts.device)
    out = torch.empty((total, length, n), dtype=torch.long, device=prompts.device)
    out[:, :P] = prompts.repeat_interleave(n_per_prompt, dim=0)
    logits_out = None
    if return_logits:
        logits_out = torch.empty((total, steps, n, V), device=prompts.device)

    per_sample = cache_bytes_per_sample(model.config, length, model.lm_head.weight.dtype)
    chunk = max(1, max_cache_bytes // per_sample)
    if max_batch is not None:
        chunk = max(1, min(chunk, max_batch))
    prompts_per_group = max(1, chunk // n_per_prompt)  # > 1 only if all completions fit
    completions_per_chunk = min(chunk, n_per_prompt)
    with _eval_mode(model):
        decoder = RotationDecoder(model)
        storage = decoder.new_cache(min(chunk, total), length - 1)  # reused by every chunk
        for i in range(0, N, prompts_per_group):
            group = prompts[i : i + prompts_per_group]  # (p, P, n)
            p = group.size(0)
            if n_per_prompt == 1:  # prefill straight into the decoding cache
                prefix = cache = decoder.new_cache(p, length - 1, storage)
            else:
                prefix = decoder.new_cache(p, P)
            first_logits = decoder(group, prefix, 0)  # (p * n, V)
            for j in range(0, n_per_prompt, completions_per_chunk):
                m = min(completions_per_chunk, n_per_prompt - j)
                if n_per_prompt > 1:
                    cache = decoder.new_cache(p * m, length - 1, storage)
                    decoder.copy_prompts(prefix, cache)
                rows = slice(i * n_per_prompt + j, i * n_per_prompt + j + p * m)
                chunk_logits = logits_out[rows] if logits_out is not None else None
                _complete(
                    decoder,
                    cache,
                    first_logits,
                    P,
                    out[rows],
                    uniforms[rows],
                    chunk_logits,
                    temperature,
                    top_k,
                )
    return (out, logits_out) if logits_out is not None else out
