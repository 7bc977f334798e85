"""The ways of training a classifier for a new recording (docs/method.md section 6), as objects.

Each method says what a recording's classifier trains on; :func:`chatemg.bench.cell.run_cell`
loops over the cell's recordings and asks it
(:meth:`~chatemg.bench.spec.TrainingMethod.train`), and merges what it returns:

- ``self`` (:class:`SelfMethod`): the support set alone;
- ``self_balanced`` (:class:`BalancedSelfMethod`): the support set with every intent counting
  equally (:func:`balanced`), no synthetic data: the control that tells how much of the
  synthetic method's gain is only its equal number of windows per intent;
- ``finetune`` (:class:`FineTuneMethod`): pre-train on the windows of the fold's
  generator-training recordings, once per distinct pool, then adapt on the support set (what
  *adapt* means per classifier is documented on it);
- ``synthetic`` (:class:`SyntheticMethod`): the support set plus the generators' synthetic
  windows (the ChatEMG method); its generators are fitted or loaded, and their windows made,
  before the first classifier trains (:meth:`TrainingMethod.prepare`); beside each recording's
  classifier it trains the two controls TSTR and TRTR, and once the cell is done it scores
  whether its synthetic windows can be told from real ones (:meth:`TrainingMethod.finish`);
- ``oracle`` (:class:`OracleMethod`): the support set plus real windows of the same recording
  that the query does not hold, as many per intent as the synthetic method adds: the perfect
  generator of this context, whose gain bounds any generator's (scenario.query=oracle_split).

A method is picked by its config (``conf/method/<name>.yaml``), whose ``class`` names its
class: adding one is a subclass of :class:`~chatemg.bench.spec.TrainingMethod` (here or in any
importable module) and that file, which also holds the label and order reports show.
"""

from __future__ import annotations

import copy
import re
from collections.abc import Callable, Mapping, Sequence
from contextlib import suppress
from dataclasses import dataclass, field

import numpy as np
from tqdm.auto import tqdm

from chatemg.bench.spec import (
    Cell,
    CellSpec,
    GeneratorSide,
    Prepared,
    ScoredRecording,
    Trained,
    TrainingMethod,
)
from chatemg.classifiers import IntentClassifier
from chatemg.errors import ConfigError
from chatemg.generators import IntentGenerator, TrainedGenerator, TrainResult, intent_models
from chatemg.intents import INTENTS, Intent
from chatemg.protocol.scenarios import Fold
from chatemg.protocol.windows import (
    Windows,
    WindowSpec,
    balanced,
    extract_windows,
    intent_chunks,
)
from chatemg.recording import RecordingSet
from chatemg.synthesis import (
    DiscriminativePool,
    DiscriminativeQuality,
    Quality,
    continuation_quality,
    single_intent_support,
    synthesize,
)
from chatemg.zoo import GeneratorStore, StoreBusy, fit_or_load_model, model_key


class SelfMethod(TrainingMethod):
    """*Self*: a fresh classifier on the recording's support windows."""

    def training_set(self, item: ScoredRecording) -> Windows:
        """The windows the recording's classifier is fitted on."""
        return item.split.support

    def train(self, item: ScoredRecording) -> Trained:
        windows = self.training_set(item)
        return Trained(self.cell.make_classifier().fit(windows.x, windows.y))


class BalancedSelfMethod(SelfMethod):
    """*Self (balanced)*: the support windows resampled so that every intent counts equally.

    Resampled rather than weighted: :meth:`IntentClassifier.fit` takes windows and labels and
    no weights, so resampling balances LDA, the forest and the transformer alike, through the
    one interface and with no classifier-specific knob (LDA's priors, a forest's class
    weights, a weighted loss each balance differently). Deterministic: the draw is seeded by
    the recording's seed (``ScoredRecording.seed``, fixed by the cell's seed and its place in
    the folds). See :func:`balanced`.
    """

    def training_set(self, item: ScoredRecording) -> Windows:
        return balanced(item.split.support, item.seed)


def evenly_drawn(windows: Windows, n: int, seed: int) -> Windows:
    """``n`` of ``windows`` (none twice), as evenly over the intents as their counts allow.

    Each intent gets an equal share; an intent with fewer windows gives all it has and the
    others share the rest (ties of the last few windows go to intents drawn at random). The
    windows are drawn at random within each intent (seeded) and keep their order, so ``n =
    len(windows)`` gives ``windows`` back unchanged.
    """
    if not 0 <= n <= len(windows):
        raise ValueError(f"cannot draw {n} of {len(windows)} windows")
    rng = np.random.default_rng(seed)
    labels, counts = np.unique(windows.y, return_counts=True)
    quota = np.zeros_like(counts)
    while quota.sum() < n:
        room = quota < counts
        share = (n - quota.sum()) // room.sum()
        if share == 0:  # fewer windows left than intents with room: one each, at random
            lucky = rng.choice(np.flatnonzero(room), size=n - quota.sum(), replace=False)
            quota[lucky] += 1
        else:
            quota[room] += np.minimum(counts[room] - quota[room], share)
    picked = [
        rng.choice(np.flatnonzero(windows.y == label), size=k, replace=False)
        for label, k in zip(labels, quota, strict=True)
    ]
    index = np.sort(np.concatenate([np.zeros(0, dtype=np.int64), *picked]))
    return Windows(windows.x[index], windows.y[index], windows.ends[index])


class FineTuneMethod(TrainingMethod):
    """*Fine-tune*: a copy of the classifier pre-trained on the fold's pool, adapted on the
    support windows. Pre-trains once per distinct pool, when its first recording comes (a
    shared pool pre-trains once for every fold), on the pool's windows at ``pretrain_stride``
    grouped by recording."""

    reads_pool = True

    def __init__(self, cell: Cell) -> None:
        super().__init__(cell)
        self.pretrained_on: dict[tuple[str, ...], IntentClassifier] = {}  # by pool

    def pretrained(self, pool_ids: tuple[str, ...]) -> IntentClassifier:
        """The classifier pre-trained on the pool ``pool_ids`` (pre-trained on first ask)."""
        if pool_ids not in self.pretrained_on:
            pool, groups = pretraining_windows(
                self.cell.recordings.subset(pool_ids), self.cell.spec
            )
            self.pretrained_on[pool_ids] = self.cell.make_classifier().pretrain(
                pool.x, pool.y, groups
            )
        return self.pretrained_on[pool_ids]

    def train(self, item: ScoredRecording) -> Trained:
        support = item.split.support
        pretrained = self.pretrained(item.fold.pool_ids)
        return Trained(copy.deepcopy(pretrained).adapt(support.x, support.y))


def pretraining_windows(train: RecordingSet, spec: CellSpec) -> tuple[Windows, np.ndarray]:
    """The fold's pre-training windows and each one's recording index (its group)."""
    pretrain_spec = WindowSpec(spec.window.length, spec.pretrain_stride, spec.window.single_intent)
    parts = [extract_windows(r, r.motions, pretrain_spec) for r in train]
    groups = np.repeat(np.arange(len(parts)), [len(p) for p in parts])
    return Windows.concatenate(parts, spec.window.length), groups


@dataclass(frozen=True)
class FoldGenerators:
    """A fold's fitted generators, their reuse keys and training chunks, per intent (the
    intents of one conditioned model share its key); how many of its models were reused from
    a store or the registry and how many trained, and their training curves by intent label."""

    generators: dict[Intent, IntentGenerator]
    keys: dict[Intent, str | None]
    chunks: dict[Intent, list[np.ndarray]]
    reused: int = 0
    trained: int = 0
    curves: dict[str, TrainResult] = field(default_factory=dict)


class SyntheticMethod(TrainingMethod):
    """*ChatEMG*: a fresh classifier on the support windows plus ``n_synthetic`` synthetic
    windows per intent, prompted from the support set by the fold's generators.

    :meth:`prepare` fits or loads every fold's generators (one per intent, or one
    intent-conditioned model for all), on the fold's pool (``Fold.pool_ids``), and with a
    store makes every recording's synthetic windows and quality continuations first
    (:func:`make_windows_busy_last`). The first
    ``nrmse_recordings`` recordings also score the generators
    (:func:`~chatemg.synthesis.continuation_quality`). Every recording trains two controls
    (:func:`controls`): train on synthetic, test on real (TSTR) beside train on real, test on
    real (TRTR). Every recording's windows go to the discriminative score, which
    :meth:`finish` computes once on them all (:class:`~chatemg.synthesis.DiscriminativePool`).
    What it learns of the generators it returns, for the cell's result.
    """

    reads_pool = True

    def __init__(self, cell: Cell) -> None:
        if cell.generators is None:
            raise ValueError("the synthetic method needs a generator")
        super().__init__(cell)
        self.side = cell.generators
        self.fitted: dict[str, FoldGenerators] = {}
        self.qualities: dict[int, dict[str, Quality]] = {}  # by ScoredRecording.index
        self.pool = DiscriminativePool(cell.spec.window.length, cell.spec.prompt_length)

    def prepare(self, scored: Sequence[ScoredRecording]) -> Prepared:
        cell = self.cell
        keys, curves, reused, trained = {}, {}, 0, 0
        for fold in cell.folds:
            made = fit_generators(cell.recordings.subset(fold.pool_ids), fold, cell.spec, self.side)
            self.fitted[fold.name] = made
            keys[fold.name] = {
                intent.label: key for intent, key in made.keys.items() if key is not None
            }
            reused, trained = reused + made.reused, trained + made.trained
            for label, curve in made.curves.items():
                if curve not in curves.values():  # a shared pool's model: once
                    curves[f"{fold.name} {label}"] = curve
        stored = any(key is not None for made in self.fitted.values() for key in made.keys.values())
        if self.side.store is not None and stored:  # augmentations' windows are never stored
            self.qualities = make_windows_busy_last(scored, self.fitted, cell.spec, self.side.store)
        return Prepared(keys, reused, trained, curves)

    def train(self, item: ScoredRecording) -> Trained:
        spec, store = self.cell.spec, self.side.store
        made = self.fitted[item.fold.name]
        synthetic = synthetic_windows(item, made, spec, store)  # read back from a store
        quality = {}
        if item.scores_generators:
            quality = (
                self.qualities[item.index]
                if item.index in self.qualities
                else generator_quality(item, made, spec, store)
            )
        self.pool.add(item.recording, synthetic, made.chunks, item.seed)
        recording, support = item.recording, item.split.support
        example = None
        if item.index == 0:  # the cell's sample figure shows its first recording
            real = single_intent_support(recording, spec.window.length, spec.support_seconds)
            example = (recording.id, real, item.query, synthetic)
        checks = controls(synthetic, support, item.seed, self.cell.make_classifier, item.extra)
        both = Windows.concatenate([support, synthetic], support.x.shape[1])
        classifier = self.cell.make_classifier().fit(both.x, both.y)
        return Trained(classifier, len(synthetic), checks, quality, example)

    def finish(self) -> dict[str, DiscriminativeQuality]:
        return self.pool.scores(self.cell.spec.seed)


def controls(
    synthetic: Windows,
    support: Windows,
    seed: int,
    make_classifier: Callable[[], IntentClassifier],
    real: Windows | None = None,
) -> dict[str, IntentClassifier]:
    """``tstr``: a fresh classifier on N synthetic windows; ``trtr``: one on N real support
    windows; with ``real`` (the oracle split's held-out single-intent windows) ``tstr_real``:
    one on N of those. The same N (the smallest set's size), each drawn as evenly over the
    intents as it allows (:func:`evenly_drawn`, seeded). Scored on the same query windows,
    they tell what a synthetic window is worth against a real one, whatever the classifier:
    ``tstr_real`` is the reference TSTR can reach, since its windows are single-intent as the
    synthetic ones are and TRTR's support windows are not; none when there are no synthetic
    windows."""
    sets = {"tstr": synthetic, "trtr": support} | ({"tstr_real": real} if real is not None else {})
    n = min(len(w) for w in sets.values())
    if n == 0:
        return {}
    drawn = {name: evenly_drawn(w, n, seed) for name, w in sets.items()}
    return {name: make_classifier().fit(w.x, w.y) for name, w in drawn.items()}


def synthetic_windows(
    item: ScoredRecording, made: FoldGenerators, spec: CellSpec, store: GeneratorStore | None
) -> Windows:
    """The recording's synthetic windows (made, or read back from ``store``)."""
    return synthesize(
        item.recording, made.generators, spec.n_synthetic, spec.window.length,
        spec.prompt_length, item.seed, store, made.keys, support_seconds=spec.support_seconds,
    )  # fmt: skip


def generator_quality(
    item: ScoredRecording, made: FoldGenerators, spec: CellSpec, store: GeneratorStore | None
) -> dict[str, Quality]:
    """The generators' scores on the recording, by intent label (intents it lacks left out)."""
    scores = {}
    for intent, generator in made.generators.items():
        quality = continuation_quality(
            item.recording, intent, generator, made.chunks[intent], spec.window.length,
            spec.prompt_length, spec.nrmse_windows, item.seed, spec.quality_samples, store,
            made.keys.get(intent),
        )  # fmt: skip
        if quality is not None:
            scores[intent.label] = quality
    return scores


def make_windows_busy_last(
    scored: Sequence[ScoredRecording],
    fitted: Mapping[str, FoldGenerators],
    spec: CellSpec,
    store: GeneratorStore,
) -> dict[int, dict[str, Quality]]:
    """Make every recording's synthetic windows (and quality continuations) in ``store``:
    first each one no other job is making (:meth:`GeneratorStore.without_waiting`), then,
    waiting, those another job was busy making; the generators' scores, by
    ``ScoredRecording.index``.

    Two jobs of one scenario (say its LDA and RF cells) thus share the sampling instead of one
    waiting for the other; a deferred recording's finished parts are read back from the store
    on the second pass. The numbers do not depend on who made what.
    """
    qualities: dict[int, dict[str, Quality]] = {}

    def make(item: ScoredRecording, into: GeneratorStore) -> None:
        made = fitted[item.fold.name]
        synthetic_windows(item, made, spec, into)
        if item.scores_generators:
            qualities[item.index] = generator_quality(item, made, spec, into)
        progress.update()

    progress = tqdm(
        total=len(scored), desc="synthetic windows (recordings)", disable=None, leave=False
    )
    eager, deferred = store.without_waiting(), []
    for item in scored:
        try:
            make(item, eager)
        except StoreBusy:
            deferred.append(item)
    for item in deferred:  # by now mostly made by the other job: read back
        make(item, store)
    progress.close()
    return qualities


def fit_generators(
    train: RecordingSet, fold: Fold, spec: CellSpec, side: GeneratorSide
) -> FoldGenerators:
    """Every intent's generator, fitted on ``train`` or loaded: one model per intent, or one
    intent-conditioned model for all (:func:`~chatemg.generators.intent_models`), fitted,
    stored and counted once, whose per-intent views the rest of the cell uses. With a store,
    first each model no other job is training, then (waiting) those another job was (as
    :func:`make_windows_busy_last` does for windows). Counts reused and trained models and
    keeps each model's training curve."""
    chunks = {intent: _training_chunks(train, fold, spec, intent) for intent in INTENTS}
    models = intent_models(side.make, INTENTS)
    provenance = {
        "scenario": fold.scenario,
        "fold": fold.name,
        "recordings": fold.pool_ids,
        "config": dict(side.config or {}),
    }
    reused: dict[int, bool] = {}  # by place in models

    def fit(index: int, into: GeneratorStore | None) -> None:
        model = models[index]
        prefix = _metric_prefix(f"generator/{fold.name}/{model.label}")
        curves = side.logger(prefix) if side.logger else False
        reused[index] = fit_or_load_model(
            model, chunks, spec.seed, into, provenance, curves, side.remote
        )

    if side.store is not None:
        for index in range(len(models)):
            with suppress(StoreBusy):  # another job trains it: fit the others, then wait
                fit(index, side.store.without_waiting())
    for index in range(len(models)):
        if index not in reused:
            fit(index, side.store)
    generators, keys, curves = {}, {}, {}
    for model in models:  # recorded in order, whoever finished first
        curve = model.generator.training_result()
        if curve is not None and curve.val_losses:
            curves[model.label] = curve
        trained = isinstance(model.generator, TrainedGenerator)
        key = model_key(model, chunks, spec.seed) if trained else None
        generators |= model.views()
        keys |= dict.fromkeys(model.intents, key)
    n_reused = sum(reused.values())
    return FoldGenerators(generators, keys, chunks, n_reused, len(models) - n_reused, curves)


def _training_chunks(
    train: RecordingSet, fold: Fold, spec: CellSpec, intent: Intent
) -> list[np.ndarray]:
    """The intent's chunks of the fold's training recordings, each long enough for a
    window and its next step; refused when there are none."""
    chunks = [c for r in train for c in intent_chunks(r, intent, spec.window.length + 1)]
    if not chunks:
        raise ValueError(
            f"fold {fold.name!r}: no {intent.label} chunk of {spec.window.length + 1}"
            " samples in its training recordings, so no generator can be trained"
        )
    return chunks


def _metric_prefix(text: str) -> str:
    """MLflow metric names allow letters, digits and ``_ - . space : /`` only."""
    return re.sub(r"[^\w\-. :/]", "-", text)


class OracleMethod(TrainingMethod):
    """*Oracle*: a fresh classifier on the support windows plus up to ``n_synthetic`` real
    windows per intent from the recording's held-out part (the oracle split's earlier query
    motions, never scored), drawn without replacement (:func:`per_intent_drawn`, seeded).

    These are the windows a perfect generator of the new context would make: the same
    recording, the same electrodes and day, single-intent as synthetic windows are. Its gain
    over Self (balanced) is the headroom of the protocol - what any generator could add at
    this count. An intent whose held-out part holds fewer windows gives all it has, and the
    run's ``n_synthetic`` column says how many were added.
    """

    def train(self, item: ScoredRecording) -> Trained:
        if item.extra is None:
            raise ConfigError(
                "method=oracle needs scenario.query=oracle_split or later_oracle: its real"
                " windows come from the query motions or the later recording held out of"
                " scoring"
            )
        added = per_intent_drawn(item.extra, self.cell.spec.n_synthetic, item.seed)
        support = item.split.support
        both = Windows.concatenate([support, added], support.x.shape[1])
        return Trained(self.cell.make_classifier().fit(both.x, both.y), len(added))


def per_intent_drawn(windows: Windows, n: int, seed: int) -> Windows:
    """Up to ``n`` windows of each intent of ``windows`` (all of an intent with fewer), drawn
    without replacement (seeded), in their order."""
    rng = np.random.default_rng(seed)
    picked = [
        rng.choice(where, size=min(n, len(where)), replace=False)
        for where in (np.flatnonzero(windows.y == label) for label in np.unique(windows.y))
    ]
    index = np.sort(np.concatenate([np.zeros(0, dtype=np.int64), *picked]))
    return Windows(windows.x[index], windows.y[index], windows.ends[index])
