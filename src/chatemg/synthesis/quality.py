"""How good a generator's continuations are, on one recording's real query windows.

The paper's NRMSE of the generated part against the real continuation beside the persistence
forecast, and the proper scores of :mod:`chatemg.generators.scores` beside their baselines; the
teacher-forced NLL where the generator has one (:meth:`IntentGenerator.nll`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import partial

import numpy as np

from chatemg.generators import IntentGenerator
from chatemg.generators.scores import (
    continuation_scores,
    discriminative_score,
    step_change_floor,
)
from chatemg.intents import Intent
from chatemg.protocol.splits import query_regions
from chatemg.protocol.windows import chunk_windows, intent_chunks
from chatemg.recording import Recording
from chatemg.zoo import GeneratorStore, chunks_digest, content_key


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
    context = generator.context_length()
    block = (length if context is None else context) + 1
    teacher = chunk_windows(chunks, block, stride=block)[:max_windows]
    if len(teacher) == 0:  # no query run long enough: score the floor on what there is
        teacher = real
    discriminative = (
        discriminative_score(real, drawn[:, 0], prompt_length, seed)
        if len(real) >= 4
        else float("nan")
    )
    return Quality(
        **scores,
        nll=generator.nll(teacher),
        nll_floor=step_change_floor(train_chunks).nll(teacher),
        discriminative=discriminative,
        n_windows=len(real),
    )
