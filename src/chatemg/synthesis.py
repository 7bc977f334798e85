"""The ChatEMG method's data: synthetic windows prompted from a recording's support set.

Prompts are the first ``prompt_length`` steps of real support windows whose prompt part holds
one intent only (so the prompt and the generator agree on what is being continued), drawn with
replacement; each intent's generator completes them and the results are labelled with that
intent. Classic augmentations transform the rest of the same real window, so their sources are
the support windows *labelled* with the intent the way the classifier's real support windows
are (by their last sample): a window whose real continuation runs into the next intent keeps
the label that continuation earned, never the prompt's. Quality is measured
on the query set's real windows the same way the paper does (NRMSE of the generated part
against the real continuation, beside the persistence forecast).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from functools import partial

import numpy as np

from chatemg.errors import WindowError
from chatemg.generators.interface import IntentGenerator
from chatemg.generators.quality import nrmse, persistence_forecast
from chatemg.generators.store import GeneratorStore, chunks_digest, content_key
from chatemg.intents import INTENTS, Intent
from chatemg.protocol.splits import query_regions, support_regions
from chatemg.protocol.windows import (
    Windows,
    WindowSpec,
    chunk_windows,
    extract_windows,
    intent_chunks,
)
from chatemg.recording import Recording


def single_intent_windows(
    recording: Recording, intent: Intent, length: int, support_seconds: float | None = None
) -> np.ndarray:
    """Windows of ``recording``'s support set that hold only ``intent``."""
    windows = _support_windows(recording, length, support_seconds, single_intent=True)
    return windows.x[windows.y == intent]


def prompt_sources(
    recording: Recording,
    intent: Intent,
    length: int,
    prompt_length: int,
    support_seconds: float | None = None,
) -> np.ndarray:
    """Support windows whose first ``prompt_length`` steps all carry ``intent``.

    Only the prompt must be of the intent: a stitched public recording's rest pieces (half a
    file, ~2.5 s) are shorter than a whole window but hold many 150-step relax prompts.
    """
    windows = _support_windows(recording, length, support_seconds)
    starts = windows.ends - (length - 1)
    prompt_labels = recording.labels[starts[:, None] + np.arange(prompt_length)]
    return windows.x[(prompt_labels == intent).all(axis=1)]


def augmentation_sources(
    recording: Recording, intent: Intent, length: int, support_seconds: float | None = None
) -> np.ndarray:
    """Support windows labelled ``intent`` by their last sample, as the Self baseline sees them.

    An augmentation keeps and perturbs a real window's continuation, so the window's label must
    describe that continuation. Sourcing augmentations from :func:`prompt_sources` instead gave
    relax windows whose continuations were open or close (a stitched support set has no whole
    relax window) labelled relax - label noise that made jitter look far worse than it is.
    """
    windows = _support_windows(recording, length, support_seconds)
    return windows.x[windows.y == intent]


def _support_windows(
    recording: Recording,
    length: int,
    support_seconds: float | None,
    single_intent: bool = False,
) -> Windows:
    """Every support window at stride 1, labelled by its last sample: what sources are cut from."""
    regions = support_regions(recording, support_seconds)
    return extract_windows(recording, regions, WindowSpec(length, 1, single_intent=single_intent))


def _sources(
    recording: Recording,
    intent: Intent,
    generator: IntentGenerator,
    length: int,
    prompt_length: int,
    support_seconds: float | None,
) -> np.ndarray:
    """The real windows ``generator`` completes for ``intent``; an error if there are none."""
    if generator.reads_continuation:
        sources = augmentation_sources(recording, intent, length, support_seconds)
        missing = f"{length}-sample window labelled {intent.label}"
    else:
        sources = prompt_sources(recording, intent, length, prompt_length, support_seconds)
        missing = f"{prompt_length}-step run of {intent.label} inside a {length}-sample window"
    if len(sources) == 0:
        raise WindowError(
            f"recording {recording.id!r}: its support set has no {missing}, so there is nothing"
            " to prompt the generator with (shorten prompt_length or window.length)"
        )
    return sources


def single_intent_support(
    recording: Recording, length: int, support_seconds: float | None = None
) -> Windows:
    """Every support window that holds one intent only, labelled with it (what prompts are)."""
    parts = []
    for intent in INTENTS:
        x = single_intent_windows(recording, intent, length, support_seconds)
        parts.append(Windows(x, np.full(len(x), int(intent), np.int8), np.full(len(x), -1)))
    return Windows.concatenate(parts, length)


def _group_size(generator: IntentGenerator, n_per_intent: int) -> int:
    """Completions per drawn prompt: the generator's ``completions_per_prompt``, at most n."""
    group = generator.completions_per_prompt
    if not isinstance(group, int) or group < 1:
        raise ValueError(f"completions_per_prompt must be an integer >= 1, got {group!r}")
    return min(group, n_per_intent)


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
    n_per_intent: int,
    length: int,
    prompt_length: int,
    seed: int,
    store: GeneratorStore | None = None,
    keys: Mapping[Intent, str | None] | None = None,
    on_intent: Callable[[], object] = lambda: None,
    support_seconds: float | None = None,
) -> Windows:
    """``n_per_intent`` synthetic windows per intent, prompted from the support set.

    Each intent's generator completes every drawn prompt ``completions_per_prompt`` times
    (:class:`~chatemg.generators.interface.IntentGenerator`), so ``ceil(n / that)`` prompts
    are drawn: a model-based generator then computes and reads each prompt's keys and values
    once for all its completions. Augmentations keep one completion per draw.

    With a ``store`` and the generators' reuse ``keys``, each intent's windows are generated
    once per (generator, sampling settings, recording, prompts, prompt length, seed) and reused
    by later jobs.
    """
    if n_per_intent < 0:
        raise ValueError(f"n_synthetic must be >= 0, got {n_per_intent}")
    if n_per_intent == 0:
        return Windows.empty(length)
    rng = np.random.default_rng(seed)
    parts = []
    for intent, generator in generators.items():
        sources = _sources(recording, intent, generator, length, prompt_length, support_seconds)
        group = _group_size(generator, n_per_intent)
        picks = sources[rng.integers(0, len(sources), size=-(-n_per_intent // group))]
        draw_seed = int(rng.integers(2**31))

        make = partial(
            _complete_picks, generator, picks, prompt_length, draw_seed, group, n_per_intent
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
        on_intent()
        parts.append(
            Windows(x=x, y=np.full(len(x), int(intent), np.int8), ends=np.full(len(x), -1))
        )
    return Windows.concatenate(parts, length)


@dataclass(frozen=True)
class Quality:
    """Mean NRMSE of a generator's continuations and of the persistence forecast."""

    nrmse: float
    nrmse_persistence: float
    n_windows: int


def continuation_quality(
    recording: Recording,
    intent: Intent,
    generator: IntentGenerator,
    length: int,
    prompt_length: int,
    max_windows: int,
    seed: int,
    store: GeneratorStore | None = None,
    key: str | None = None,
) -> Quality | None:
    """NRMSE on up to ``max_windows`` real query windows of ``intent`` (None if it has none).

    The windows are cut from the query motions' whole captures (:func:`chunk_windows`).

    With a ``store`` and the generator's reuse ``key`` the continuations are made once and
    shared by every job that scores the same generator on the same recording.
    """
    chunks = intent_chunks(recording, intent, length, regions=query_regions(recording))
    real = chunk_windows(chunks, length, stride=length // 4)
    if len(real) == 0:
        return None
    rng = np.random.default_rng(seed)
    real = real[np.sort(rng.permutation(len(real))[:max_windows])]
    make = partial(generator.complete, real, prompt_length, seed=seed)
    if store is None or key is None:
        generated = make()
    else:
        identity = {
            "generator": key, "sampling": generator.sampling_settings(),
            "real": chunks_digest([real]), "prompt": prompt_length,
        }  # fmt: skip
        generated = store.windows(content_key({**identity, "seed": seed}), make)
    return Quality(
        nrmse=float(nrmse(real, generated, prompt_length).mean()),
        nrmse_persistence=float(
            nrmse(real, persistence_forecast(real, prompt_length), prompt_length).mean()
        ),
        n_windows=len(real),
    )
