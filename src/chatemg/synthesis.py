"""The ChatEMG method's data: synthetic windows prompted from a recording's support set.

Prompts are the first ``prompt_length`` steps of real support windows whose prompt part holds
one intent only (so the prompt and the generator agree on what is being continued), drawn with
replacement; each intent's generator completes them and the results are labelled with that
intent. Classic augmentations transform the rest of the same real window, so their sources are
the support windows *labelled* with the intent the way the classifier's real support windows
are (by their last sample): a window whose real continuation runs into the next intent keeps
the label that continuation earned, never the prompt's. Quality is measured
on the query set's real windows: the paper's NRMSE of the generated part against the real
continuation beside the persistence forecast, and the proper scores of
:mod:`chatemg.generators.scores` beside their baselines.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import partial

import numpy as np

from chatemg.errors import WindowError
from chatemg.generators import IntentGenerator
from chatemg.generators.scores import (
    continuation_scores,
    discriminative_score,
    step_change_floor,
)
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
from chatemg.zoo import GeneratorStore, chunks_digest, content_key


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

    Only the prompt must be of the intent: a window that ends just after a change of intent
    still holds a prompt of the intent before the change.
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
    relax windows whose continuations were open or close labelled relax - label noise that made
    jitter look far worse than it is.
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
    """Completions per drawn prompt: at most the generator's ``completions_per_prompt``, and
    balanced over the fewest prompts that reach n, so that little is generated past n (50 at
    up to 16 a prompt: 4 prompts x 13, not 4 x 16 with 14 thrown away)."""
    group = generator.completions_per_prompt
    if not isinstance(group, int) or group < 1:
        raise ValueError(f"completions_per_prompt must be an integer >= 1, got {group!r}")
    prompts = -(-n_per_intent // group)
    return -(-n_per_intent // prompts)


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
        parts.append(
            Windows(x=x, y=np.full(len(x), int(intent), np.int8), ends=np.full(len(x), -1))
        )
    return Windows.concatenate(parts, length)


@dataclass(frozen=True)
class Quality:
    """A generator's scores on one recording's query windows of one intent, with baselines.

    See :mod:`chatemg.generators.scores`: ``nll`` (None for a generator without a likelihood)
    beside the step-change ``nll_floor``; energy scores of ``samples`` completions per prompt
    beside persistence, random walks and nearest training continuations; the paper's NRMSE of
    one completion; and the discriminative score of real against synthetic continuations.
    """

    nrmse: float
    nrmse_persistence: float
    energy_score: float
    energy_score_persistence: float
    energy_score_random_walk: float
    energy_score_nearest: float
    nll: float | None
    nll_floor: float
    discriminative: float
    n_windows: int


def continuation_quality(
    recording: Recording,
    intent: Intent,
    generator: IntentGenerator,
    train_chunks: Sequence[np.ndarray],
    length: int,
    prompt_length: int,
    max_windows: int,
    seed: int,
    samples: int = 8,
    store: GeneratorStore | None = None,
    key: str | None = None,
) -> Quality | None:
    """Scores on up to ``max_windows`` real query windows of ``intent`` (None if it has none).

    The windows are cut from the query motions' whole captures (:func:`chunk_windows`); each
    prompt is completed ``samples`` times. ``train_chunks`` are the generator's training
    chunks, which the baselines and the floor are fitted on.

    With a ``store`` and the generator's reuse ``key`` the continuations are made once and
    shared by every job that scores the same generator on the same recording.
    """
    chunks = intent_chunks(recording, intent, length, regions=query_regions(recording))
    real = chunk_windows(chunks, length, stride=length // 4)
    if len(real) == 0:
        return None
    rng = np.random.default_rng(seed)
    real = real[np.sort(rng.permutation(len(real))[:max_windows])]
    make = partial(generator.complete, np.repeat(real, samples, axis=0), prompt_length, seed=seed)
    if store is None or key is None:
        generated = make()
    else:
        identity = {
            "generator": key, "sampling": generator.sampling_settings(),
            "real": chunks_digest([real]), "prompt": prompt_length, "samples": samples,
        }  # fmt: skip
        generated = store.windows(content_key({**identity, "seed": seed}), make)
    drawn = generated.reshape(len(real), samples, *real.shape[1:])
    scores = continuation_scores(real, drawn, prompt_length, train_chunks, seed)
    block = getattr(getattr(generator, "model", None), "block_size", length) + 1
    teacher = chunk_windows(chunks, block, stride=block)[:max_windows]
    if len(teacher) == 0:  # no query run long enough: score the floor on what there is
        teacher = real
    nll = getattr(generator, "nll", None)
    discriminative = (
        discriminative_score(real, drawn[:, 0], prompt_length, seed)
        if len(real) >= 4
        else float("nan")
    )
    return Quality(
        **scores,
        nll=nll(teacher) if nll is not None else None,
        nll_floor=step_change_floor(train_chunks).nll(teacher),
        discriminative=discriminative,
        n_windows=len(real),
    )
