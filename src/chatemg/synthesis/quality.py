"""How good a generator's continuations are, on one recording's real query windows.

The paper's NRMSE of the generated part against the real continuation beside the persistence
forecast, and the proper scores of :mod:`chatemg.generators.scoring.scores` beside their baselines;
the teacher-forced NLL where the generator has one (:meth:`IntentGenerator.nll`) beside both
floors; and the fidelity measures of :mod:`chatemg.generators.scoring.fidelity`, on the same
windows. Whether a classifier tells the synthetic windows from real ones is scored once per cell, on
all its recordings (:class:`DiscriminativePool`, :mod:`chatemg.generators.scoring.discriminative`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import partial

import numpy as np

from chatemg.generators import IntentGenerator
from chatemg.generators.scoring.discriminative import (
    Discrimination,
    discriminative_accuracy,
    discriminative_floor,
    scorable,
)
from chatemg.generators.scoring.fidelity import continuation_fidelity
from chatemg.generators.scoring.scores import (
    continuation_scores,
    energy_score_real,
    momentum_floor,
    persistence_forecast,
    random_walk,
    step_change_floor,
)
from chatemg.intents import Intent
from chatemg.protocol.splits import query_regions
from chatemg.protocol.windows import Windows, chunk_window_origins, chunk_windows, intent_chunks
from chatemg.recording import Recording
from chatemg.tracking import DISCRIMINATIVE_METRICS, FIDELITY_FIELDS
from chatemg.zoo import GeneratorStore, chunks_digest, content_key


@dataclass(frozen=True)
class Quality:
    """A generator's scores on one recording's query windows of one intent, with baselines.

    See :mod:`chatemg.generators.scoring.scores`: ``nll`` (None for a generator without a
    likelihood) beside the step-change ``nll_floor``; energy scores of ``samples`` completions per
    prompt beside persistence, random walks and nearest training continuations; the paper's NRMSE of
    one completion. (Whether a classifier tells synthetic windows from real ones is scored
    over all of a cell's recordings at once: :class:`DiscriminativePool`.)
    ``nll_floor_momentum`` is the stronger floor that also knows the previous change; the
    fields of :data:`chatemg.tracking.FIDELITY_FIELDS` are those of
    :func:`~chatemg.generators.scoring.fidelity.continuation_fidelity` (generated, and real as
    ``_real``), the measures that say why a generator misses its baselines.
    ``energy_score_real`` is the real-vs-real reference on the same prompts
    (:func:`~chatemg.generators.scoring.scores.energy_score_real`; None where the recording
    holds too few windows apart): what real windows of the context score, the 1 of the dose
    axis (an upper bound of a perfect generator's score).
    """

    nrmse: float
    nrmse_persistence: float
    energy_score: float
    energy_score_persistence: float
    energy_score_random_walk: float
    energy_score_nearest: float
    nll: float | None
    nll_floor: float
    n_windows: int
    nll_floor_momentum: float
    ac1_changes: float
    ac1_changes_real: float
    step_size: float
    step_size_real: float
    std: float
    std_real: float
    ks_changes: float
    corr_distance: float
    cross_corr_changes: float
    cross_corr_changes_real: float
    step_size_ratio: float
    ac10_changes: float
    ac10_changes_real: float
    burst_rate: float
    burst_rate_real: float
    energy_score_real: float | None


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
    stride = length // 4
    every = chunk_windows(chunks, length, stride)
    if len(every) == 0:
        return None
    rng = np.random.default_rng(seed)
    picked = np.sort(rng.permutation(len(every))[:max_windows])
    real = every[picked]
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
    origins = chunk_window_origins(chunks, length, stride)
    reference = energy_score_real(every, origins, picked, prompt_length, samples, seed)
    fidelity = continuation_fidelity(real, drawn, prompt_length)
    context = generator.context_length()
    block = (length if context is None else context) + 1
    teacher = chunk_windows(chunks, block, stride=block)[:max_windows]
    if len(teacher) == 0:  # no query run long enough: score the floor on what there is
        teacher = real
    return Quality(
        **scores,
        energy_score_real=reference,
        nll=generator.nll(teacher),
        nll_floor=step_change_floor(train_chunks).nll(teacher),
        nll_floor_momentum=momentum_floor(train_chunks).nll(teacher),
        n_windows=len(real),
        **{name: float(fidelity[name]) for name in FIDELITY_FIELDS},
    )


#: What a :class:`DiscriminativePool` keeps per intent: four sets of windows and the
#: recording (its group) of each window, the same for all four.
_POOLED = ("real", "generator", "persistence", "random_walk", "groups")


@dataclass(frozen=True)
class DiscriminativeQuality:
    """How well a classifier tells one intent's synthetic windows from real ones, beside the
    floor (two halves of the real windows) and the trivial generators, persistence and a random
    walk, prompted as the generator was (:mod:`chatemg.generators.scoring.discriminative`)."""

    generator: Discrimination
    floor: Discrimination
    persistence: Discrimination
    random_walk: Discrimination

    def metrics(self) -> dict[str, float]:
        """The values of :data:`chatemg.tracking.DISCRIMINATIVE_METRICS`, by name."""
        found = self.generator
        values = (
            found.accuracy, found.ci_low, found.ci_high, self.floor.accuracy,
            self.persistence.accuracy, self.random_walk.accuracy,
        )  # fmt: skip
        return dict(zip(DISCRIMINATIVE_METRICS, map(float, values), strict=True))


class DiscriminativePool:
    """A cell's windows for the discriminative score, per intent, added recording by recording.

    Pooled over the cell's recordings because one recording holds too few real windows whose
    generated parts do not overlap (256-step windows of the public data: about 3 per intent
    and recording on CIIL, 11 on the Myo Armband Dataset), and windows cut closer share
    generated steps. Scored with each recording as a group
    (:func:`~chatemg.generators.scoring.discriminative.discriminative_accuracy`): a fold holds out
    whole recordings, so no window is scored by a neighbour, by its own prompt's other
    completions, or (for an augmentation) by the real window it perturbs.

    From each recording (:meth:`add`) and intent: its real single-intent windows of every
    motion (support and query), cut every ``length - prompt_length`` samples so that their
    generated parts (all the features read) never overlap; as many of the cell's synthetic
    windows of the intent (drawn, seeded), which continue prompts of the same support motion;
    and persistence and a random walk of the fold's training chunks on those synthetic
    windows' prompts. Every recording adds as many of each, so which recording a window came
    from says nothing of its class.
    """

    def __init__(self, length: int, prompt_length: int) -> None:
        self.length, self.prompt_length = length, prompt_length
        self.windows: dict[Intent, dict[str, list[np.ndarray]]] = {}
        self.recordings = 0

    def add(
        self,
        recording: Recording,
        synthetic: Windows,
        train_chunks: Mapping[Intent, Sequence[np.ndarray]],
        seed: int,
    ) -> None:
        """The recording's windows of every intent of ``train_chunks`` (see the class doc)."""
        rng = np.random.default_rng(seed)
        prompt = self.prompt_length
        for intent, chunks in train_chunks.items():
            runs = intent_chunks(recording, intent, self.length, regions=recording.motions)
            real = chunk_windows(runs, self.length, stride=self.length - prompt)
            made = synthetic.x[synthetic.y == intent]
            n = min(len(real), len(made))
            if n == 0:
                continue
            made = made[np.sort(rng.permutation(len(made))[:n])]
            walks = random_walk(made, prompt, chunks, 1, int(rng.integers(2**31)))[:, 0]
            real = real[np.sort(rng.permutation(len(real))[:n])]
            group = np.full(n, self.recordings)
            drawn = (real, made, persistence_forecast(made, prompt), walks, group)
            sets = self.windows.setdefault(intent, {name: [] for name in _POOLED})
            for name, windows in zip(_POOLED, drawn, strict=True):
                sets[name].append(windows)
        self.recordings += 1

    def scores(self, seed: int) -> dict[str, DiscriminativeQuality]:
        """Per intent label, the scores of the pooled windows (seeded); an intent with too few
        windows for the floor's halves (:func:`~chatemg.generators.scoring.discriminative.scorable`)
        is left out."""
        out = {}
        for intent, sets in self.windows.items():
            real, generator, persistence, walks, groups = (np.concatenate(sets[k]) for k in _POOLED)
            if not scorable(np.unique(groups, return_counts=True)[1] // 2):
                continue  # too few for the floor's halves, so too few to read a score against
            score = partial(discriminative_accuracy, real, prompt_length=self.prompt_length,
                            seed=seed, real_groups=groups, synthetic_groups=groups)  # fmt: skip
            out[intent.label] = DiscriminativeQuality(
                score(generator), discriminative_floor(real, self.prompt_length, seed, groups),
                score(persistence), score(walks),
            )  # fmt: skip
        return out
