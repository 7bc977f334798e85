"""One benchmark cell - (scenario, method, generator, classifier) - over all its folds.

For every fold: the generators (synthetic method) are trained on the fold's generator pool
(``Fold.pool_ids``: shared by all folds of a scenario unless ``generator_pool=per_fold``) once
per intent, or loaded from the reuse store, which is keyed by the pool's content, so the other
folds and other experiments with the same pool and config load them; the finetune method
pre-trains its classifier on the same pool, once per distinct pool (so Fine-tune and the
generators learn from the same other subjects' data, and a shared pool pre-trains once for
every fold); then every intent-inferral recording is split into support
and query, a classifier is trained by the method and scored on the query windows. For the
synthetic method, the first ``nrmse_recordings`` recordings also score the generators
(:func:`~chatemg.synthesis.continuation_quality`) and train-on-synthetic-test-on-real: a
classifier trained on the recording's synthetic windows alone, scored on its query windows.
The result is one row per recording, which is all the statistics and reports need:
``accuracy`` over every query window (the paper's number) and ``accuracy_pure`` over the
single-intent ones (NaN if it has none), so that a method trained on single-intent windows
(synthetic ones all are) is also read on the windows that match them.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Iterator, Mapping
from contextlib import suppress
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any

import numpy as np
import pandas as pd
from tqdm.auto import tqdm

from chatemg.bench.methods import Method, train_classifier
from chatemg.classifiers import IntentClassifier
from chatemg.errors import ConfigError, ScenarioError
from chatemg.generators import IntentGenerator, TrainedGenerator, TrainResult
from chatemg.intents import INTENTS, Intent
from chatemg.protocol.scenarios import Fold
from chatemg.protocol.splits import SupportQuery, split_support_query
from chatemg.protocol.windows import (
    Windows,
    WindowSpec,
    extract_windows,
    intent_chunks,
    single_intent_mask,
)
from chatemg.recording import Recording, RecordingSet
from chatemg.synthesis import (
    Quality,
    continuation_quality,
    single_intent_support,
    synthesize,
)
from chatemg.zoo import GeneratorStore, RemoteModels, StoreBusy, fit_or_load, reuse_key

RESULT_COLUMNS = (
    "fold", "subject", "session", "condition", "recording", "n_support", "n_synthetic",
    "n_query", "accuracy", "n_query_pure", "accuracy_pure",
)  # fmt: skip


class QueryMode(StrEnum):
    """Where a recording's classifier is scored.

    ``same_recording`` (the paper): the motions after the support motion. ``later_recordings``:
    the later intent-inferral recordings of the same subject and session in the fold - a
    classifier trained at the start of a session and used afterwards; the session's last
    recording then has no query and is not scored.
    """

    SAME_RECORDING = "same_recording"
    LATER_RECORDINGS = "later_recordings"


@dataclass(frozen=True)
class CellSpec:
    """What one cell runs, besides the data and the model factories."""

    method: Method
    window: WindowSpec = WindowSpec()
    prompt_length: int = 150
    n_synthetic: int = 1000
    pretrain_stride: int = 32
    nrmse_windows: int = 100
    nrmse_recordings: int = 3
    quality_samples: int = 8  # completions per quality prompt (the energy score needs >= 2)
    seed: int = 0
    support_seconds: float | None = None
    query: QueryMode = QueryMode.SAME_RECORDING

    def __post_init__(self) -> None:
        if self.support_seconds is not None and self.support_seconds <= 0:
            raise ConfigError(f"support_seconds must be > 0, got {self.support_seconds}")
        if self.quality_samples < 1:
            raise ConfigError(f"quality_samples must be >= 1, got {self.quality_samples}")
        if self.n_synthetic < 0:
            raise ConfigError(f"n_synthetic must be >= 0, got {self.n_synthetic}")
        if not 0 < self.prompt_length < self.window.length:
            raise ConfigError(
                f"prompt_length ({self.prompt_length}) must lie between 0 and window.length"
                f" ({self.window.length}), exclusive"
            )


@dataclass
class CellResult:
    """Per-recording accuracies and, for the synthetic method, generator quality per intent."""

    recordings: pd.DataFrame
    quality: dict[str, list[Quality]] = field(default_factory=dict)
    tstr: list[float] = field(default_factory=list)  # per scored recording (see run_cell)
    generators_reused: int = 0
    generators_trained: int = 0
    examples: dict[str, Any] = field(default_factory=dict)
    generator_keys: dict[str, dict[str, str]] = field(default_factory=dict)  # fold -> intent
    curves: dict[str, TrainResult] = field(default_factory=dict)  # "<fold> <intent>" -> result


@dataclass(frozen=True)
class _Scored:
    """One intent-inferral recording the cell scores, in the cell's order."""

    fold: Fold
    recording: Recording
    split: SupportQuery
    query: Windows
    pure: np.ndarray
    seed: int  # of its sampling: fixed by its place in the folds, whatever order it is made in
    scores_generators: bool  # among the first ``nrmse_recordings``: quality and TSTR too


@dataclass(frozen=True)
class _FoldGenerators:
    """A fold's fitted generators, their reuse keys and training chunks, per intent."""

    generators: dict[Intent, IntentGenerator]
    keys: dict[Intent, str | None]
    chunks: dict[Intent, list[np.ndarray]]


def run_cell(
    recordings: RecordingSet,
    folds: list[Fold],
    spec: CellSpec,
    make_classifier: Callable[[], IntentClassifier],
    make_generator: Callable[[], IntentGenerator] | None = None,
    store: GeneratorStore | None = None,
    progress: Callable[[str], None] = lambda _: None,
    logger: Callable[[str], Any] | None = None,
    generator_config: Mapping[str, Any] | None = None,
    remote: RemoteModels | None = None,
) -> CellResult:
    """Evaluate the cell on every intent-inferral recording of every fold (see module doc).

    ``generator_config`` (the generator's config, e.g. Hydra's) is stored with each trained
    generator, so that ``chatemg-adapt`` can rebuild it from the store alone; ``remote`` (the
    tracking server's registry) serves generators the store lacks and receives those trained.

    With a ``store``, the synthetic method first makes every model, synthetic window and
    quality continuation the cell needs, each one no other job is making before the busy ones
    (:meth:`GeneratorStore.without_waiting`), then trains and scores the classifiers in order:
    two jobs of one scenario (say its LDA and RF cells) share the generators' training and
    sampling instead of one waiting for the other. The numbers do not depend on who made what.
    """
    result = CellResult(pd.DataFrame(columns=RESULT_COLUMNS))
    scored = list(_scored_recordings(recordings, folds, spec))
    fitted: dict[str, _FoldGenerators] = {}
    qualities: dict[int, dict[str, Quality]] = {}
    if spec.method is Method.SYNTHETIC:
        if make_generator is None:
            raise ValueError("the synthetic method needs a generator")
        for fold in folds:
            fitted[fold.name] = _fit_generators(
                recordings.subset(fold.pool_ids), fold, spec, make_generator, store, result,
                logger, generator_config, remote,
            )  # fmt: skip
            result.generator_keys[fold.name] = {
                intent.label: key
                for intent, key in fitted[fold.name].keys.items()
                if key is not None
            }
        stored = any(key is not None for made in fitted.values() for key in made.keys.values())
        if store is not None and stored:  # augmentations' windows are never stored: made once
            qualities = _make_synthetic_first_free(scored, fitted, spec, store)
    pretrained_on: dict[tuple[str, ...], IntentClassifier] = {}  # Fine-tune's, by pool
    rows = []
    for index, item in enumerate(scored):
        recording, split, query, pure = item.recording, item.split, item.query, item.pure
        pretrained = synthetic = None
        if spec.method is Method.FINETUNE:
            pool_ids = item.fold.pool_ids
            pretrained = pretrained_on.get(pool_ids)
            if pretrained is None:
                pool, groups = _pretraining_windows(recordings.subset(pool_ids), spec)
                pretrained = make_classifier().pretrain(pool.x, pool.y, groups)
                pretrained_on[pool_ids] = pretrained
        if spec.method is Method.SYNTHETIC:
            made = fitted[item.fold.name]
            synthetic = _synthetic(item, made, spec, store)  # read back from a store
            if item.scores_generators:
                quality = (
                    qualities[index] if index in qualities else _quality(item, made, spec, store)
                )
                for label, score in quality.items():
                    result.quality.setdefault(label, []).append(score)
                tstr = train_classifier(Method.SELF, make_classifier(), synthetic)
                result.tstr.append(float(np.mean(tstr.predict(query.x) == query.y)))
            if "synthetic" not in result.examples:
                real = single_intent_support(recording, spec.window.length, spec.support_seconds)
                result.examples["synthetic"] = (recording.id, real, query, synthetic)
        classifier = train_classifier(
            spec.method, make_classifier(), split.support,
            pretrained=pretrained, synthetic=synthetic,
        )  # fmt: skip
        correct = classifier.predict(query.x) == query.y
        accuracy = float(np.mean(correct))
        rows.append(
            {
                "fold": item.fold.name,
                "subject": recording.subject,
                "session": recording.session,
                "condition": recording.condition,
                "recording": recording.id,
                "n_support": len(split.support),
                "n_synthetic": len(synthetic) if synthetic is not None else 0,
                "n_query": len(query),
                "accuracy": accuracy,
                "n_query_pure": int(pure.sum()),
                "accuracy_pure": float(np.mean(correct[pure])) if pure.any() else np.nan,
            }
        )
        progress(f"{item.fold.name} {recording.id}: accuracy {accuracy:.3f}")
    if not rows:
        raise ScenarioError(
            f"query={spec.query}: no intent-inferral recording has a later recording of its"
            " subject and session to be scored on; the scenario needs two or more per session"
        )
    result.recordings = pd.DataFrame(rows, columns=RESULT_COLUMNS)
    return result


def _scored_recordings(
    recordings: RecordingSet, folds: list[Fold], spec: CellSpec
) -> Iterator[_Scored]:
    """Every recording with something to be scored on, in fold order; the first
    ``nrmse_recordings`` of them also score the generators."""
    n_scored = 0
    for fold_index, fold in enumerate(folds):
        for rec_index, rec_id in enumerate(fold.infer_ids):
            recording = recordings[rec_id]
            split = split_support_query(recording, spec.window, spec.support_seconds)
            query, pure = _query(recordings, fold, rec_id, split.query, spec)
            if query is None:
                continue
            yield _Scored(
                fold, recording, split, query, pure,
                seed=spec.seed + 1000 * fold_index + rec_index,
                scores_generators=n_scored < spec.nrmse_recordings,
            )  # fmt: skip
            n_scored += 1


def _synthetic(
    item: _Scored, made: _FoldGenerators, spec: CellSpec, store: GeneratorStore | None
) -> Windows:
    return synthesize(
        item.recording, made.generators, spec.n_synthetic, spec.window.length,
        spec.prompt_length, item.seed, store, made.keys, support_seconds=spec.support_seconds,
    )  # fmt: skip


def _quality(
    item: _Scored, made: _FoldGenerators, spec: CellSpec, store: GeneratorStore | None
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


def _make_synthetic_first_free(
    scored: list[_Scored],
    fitted: Mapping[str, _FoldGenerators],
    spec: CellSpec,
    store: GeneratorStore,
) -> dict[int, dict[str, Quality]]:
    """Make every recording's synthetic windows (and quality continuations) in the store,
    those another job is busy making last; the generators' scores, by index in ``scored``.

    A deferred recording's finished parts are read back from the store on the second pass.
    """
    qualities: dict[int, dict[str, Quality]] = {}

    def make(index: int, item: _Scored, into: GeneratorStore) -> None:
        made = fitted[item.fold.name]
        _synthetic(item, made, spec, into)
        if item.scores_generators:
            qualities[index] = _quality(item, made, spec, into)
        progress.update()

    progress = tqdm(
        total=len(scored), desc="synthetic windows (recordings)", disable=None, leave=False
    )
    eager, deferred = store.without_waiting(), []
    for index, item in enumerate(scored):
        try:
            make(index, item, eager)
        except StoreBusy:
            deferred.append((index, item))
    for index, item in deferred:  # by now mostly made by the other job: read back
        make(index, item, store)
    progress.close()
    return qualities


def _query(
    recordings: RecordingSet, fold: Fold, rec_id: str, same: Windows, spec: CellSpec
) -> tuple[Windows | None, np.ndarray]:
    """The windows a recording's classifier is scored on (None: nothing to score it on), and
    which of them hold a single intent."""
    this = recordings[rec_id]
    if spec.query is QueryMode.SAME_RECORDING:
        return same, single_intent_mask(this, same)
    ids = list(fold.infer_ids)
    later = [
        recordings[i]
        for i in ids[ids.index(rec_id) + 1 :]
        if (recordings[i].subject, recordings[i].session) == (this.subject, this.session)
    ]
    if not later:
        return None, np.zeros(0, dtype=bool)
    parts = [extract_windows(r, r.motions, spec.window) for r in later]
    pure = np.concatenate([single_intent_mask(r, p) for r, p in zip(later, parts, strict=True)])
    return Windows.concatenate(parts, spec.window.length), pure


def _fit_generators(
    train: RecordingSet,
    fold: Fold,
    spec: CellSpec,
    make_generator: Callable[[], IntentGenerator],
    store: GeneratorStore | None,
    result: CellResult,
    logger: Callable[[str], Any] | None,
    config: Mapping[str, Any] | None,
    remote: RemoteModels | None,
) -> _FoldGenerators:
    """One generator per intent, fitted or loaded; with a store, the intents another job is
    training come last (see :func:`run_cell`)."""
    chunks, generators, reused = {}, {}, {}
    for intent in INTENTS:
        chunks[intent] = [
            c for r in train for c in intent_chunks(r, intent, spec.window.length + 1)
        ]
        if not chunks[intent]:
            raise ValueError(
                f"fold {fold.name!r}: no {intent.label} chunk of {spec.window.length + 1}"
                " samples in its training recordings, so no generator can be trained"
            )
        generators[intent] = make_generator()
    provenance = {
        "scenario": fold.scenario,
        "fold": fold.name,
        "recordings": fold.pool_ids,
        "config": dict(config or {}),
    }

    def fit(intent: Intent, into: GeneratorStore | None) -> None:
        curves = (
            logger(_metric_prefix(f"generator/{fold.name}/{intent.label}")) if logger else False
        )
        reused[intent] = fit_or_load(
            generators[intent], chunks[intent], intent, spec.seed, into, provenance, curves,
            remote,
        )  # fmt: skip

    if store is not None:
        for intent in INTENTS:
            with suppress(StoreBusy):  # another job trains it: fit the others, then wait
                fit(intent, store.without_waiting())
    for intent in INTENTS:
        if intent not in reused:
            fit(intent, store)
    keys = {}
    for intent in INTENTS:  # counted and recorded in intent order, whoever finished first
        generator = generators[intent]
        result.generators_reused += reused[intent]
        result.generators_trained += not reused[intent]
        trained_result = getattr(generator, "result", None)
        fresh = trained_result not in result.curves.values()  # a shared pool's model: once
        if isinstance(trained_result, TrainResult) and trained_result.val_losses and fresh:
            result.curves[f"{fold.name} {intent.label}"] = trained_result
        trained = isinstance(generator, TrainedGenerator)
        keys[intent] = reuse_key(generator, chunks[intent], intent, spec.seed) if trained else None
    return _FoldGenerators(generators, keys, chunks)


def _metric_prefix(text: str) -> str:
    """MLflow metric names allow letters, digits and ``_ - . space : /`` only."""
    return re.sub(r"[^\w\-. :/]", "-", text)


def _pretraining_windows(train: RecordingSet, spec: CellSpec) -> tuple[Windows, np.ndarray]:
    """The fold's pre-training windows and each one's recording index (its group)."""
    pretrain_spec = WindowSpec(spec.window.length, spec.pretrain_stride, spec.window.single_intent)
    parts = [extract_windows(r, r.motions, pretrain_spec) for r in train]
    groups = np.repeat(np.arange(len(parts)), [len(p) for p in parts])
    return Windows.concatenate(parts, spec.window.length), groups
