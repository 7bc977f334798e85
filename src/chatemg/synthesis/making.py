"""Synthetic windows: each intent's generator completes prompts drawn from the support set.

Prompts (:func:`~chatemg.synthesis.sources.generator_sources`) are drawn with replacement;
each intent's generator completes them and the results are labelled with that intent. With a
store, the windows are made once and read back by later jobs.
"""

from __future__ import annotations

from collections.abc import Mapping
from functools import partial

import numpy as np

from chatemg.errors import ConfigError
from chatemg.generators import IntentGenerator
from chatemg.intents import Intent
from chatemg.protocol.windows import Windows
from chatemg.recording import Recording
from chatemg.synthesis.sources import generator_sources
from chatemg.zoo import GeneratorStore, chunks_digest, content_key


def check_n_synthetic(n_synthetic: int, name: str = "n_synthetic") -> int:
    """``n_synthetic``, the synthetic windows per intent, checked by the one rule every door
    reads it by (the bench's cell, ``chatemg-adapt --n-synthetic``, :func:`synthesize`): an
    integer >= 0, 0 for none (then the support set alone, Self (balanced)). ``name``: how the
    caller's user wrote it."""
    if n_synthetic < 0:
        raise ConfigError(f"{name} must be >= 0, got {n_synthetic}")
    return n_synthetic


def _group_size(generator: IntentGenerator, n_synthetic: int) -> int:
    """Completions per drawn prompt: at most the generator's ``completions_per_prompt``, and
    balanced over the fewest prompts that reach n, so that little is generated past n (50 at
    up to 16 a prompt: 4 prompts x 13, not 4 x 16 with 14 thrown away)."""
    group = generator.completions_per_prompt
    if not isinstance(group, int) or group < 1:
        raise ValueError(f"completions_per_prompt must be an integer >= 1, got {group!r}")
    prompts = -(-n_synthetic // group)
    return -(-n_synthetic // prompts)


def _complete_picks(
    generator: IntentGenerator,
    picks: np.ndarray,
    prompt_length: int,
    seed: int,
    group: int,
    n: int,
) -> np.ndarray:
    """The first ``n`` of ``group`` completions of each picked window."""
    return generator.complete_grouped(picks, prompt_length, seed, group)[:n]


def synthesize(
    recording: Recording,
    generators: Mapping[Intent, IntentGenerator],
    n_synthetic: int,
    length: int,
    prompt_length: int,
    seed: int,
    store: GeneratorStore | None = None,
    keys: Mapping[Intent, str | None] | None = None,
    support_seconds: float | None = None,
) -> Windows:
    """``n_synthetic`` synthetic windows per intent, prompted from the support set.

    Each intent's generator completes every drawn prompt ``completions_per_prompt`` times
    (:class:`~chatemg.generators.interface.IntentGenerator`), so ``ceil(n / that)`` prompts
    are drawn: a model-based generator then computes and reads each prompt's keys and values
    once for all its completions. Augmentations keep one completion per draw.

    With a ``store`` and the generators' reuse ``keys``, each intent's windows are generated
    once per (generator, sampling settings, recording, prompts, prompt length, seed) and reused
    by later jobs.
    """
    if check_n_synthetic(n_synthetic) == 0:
        return Windows.empty(length)
    rng = np.random.default_rng(seed)
    parts = []
    for intent, generator in generators.items():
        sources = generator_sources(
            recording, intent, generator, length, prompt_length, support_seconds
        )
        group = _group_size(generator, n_synthetic)
        picks = sources[rng.integers(0, len(sources), size=-(-n_synthetic // group))]
        draw_seed = int(rng.integers(2**31))

        make = partial(
            _complete_picks, generator, picks, prompt_length, draw_seed, group, n_synthetic
        )
        key = (keys or {}).get(intent)
        if store is None or key is None:
            x = make()
        else:
            cache_key = content_key(
                {"generator": key, "sampling": generator.sampling_settings(),
                 "recording": recording.id, "prompts": chunks_digest([picks]),
                 "prompt_length": prompt_length, "seed": draw_seed,
                 "completions_per_prompt": group}
            )  # fmt: skip
            x = store.windows(cache_key, make)
        parts.append(
            Windows(x=x, y=np.full(len(x), int(intent), np.int8), ends=np.full(len(x), -1))
        )
    return Windows.concatenate(parts, length)
