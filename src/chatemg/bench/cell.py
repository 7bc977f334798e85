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
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any

import numpy as np
import pandas as pd
from tqdm.auto import tqdm

from chatemg.bench.methods import Method, train_classifier
from chatemg.classifiers.base import IntentClassifier
from chatemg.errors import ConfigError, ScenarioError
from chatemg.generators.interface import IntentGenerator, TrainedGenerator
from chatemg.generators.reuse import RemoteModels, fit_or_load, reuse_key
from chatemg.generators.store import GeneratorStore
from chatemg.generators.training import TrainResult
from chatemg.intents import INTENTS, Intent
from chatemg.protocol.scenarios import Fold
from chatemg.protocol.splits import split_support_query
from chatemg.protocol.windows import (
    Windows,
    WindowSpec,
    extract_windows,
    intent_chunks,
    single_intent_mask,
)
from chatemg.recording import RecordingSet
from chatemg.synthesis import (
    Quality,
    continuation_quality,
    single_intent_support,
    synthesize,
)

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
    """
    result = CellResult(pd.DataFrame(columns=RESULT_COLUMNS))
    rows = []
    generating = tqdm(
        total=sum(len(f.infer_ids) for f in folds) * len(INTENTS),
        desc="synthetic windows (recording x intent)",
        disable=spec.method is not Method.SYNTHETIC or None,  # None: only on a terminal
        leave=False,
    )
    pretrained_on: dict[tuple[str, ...], IntentClassifier] = {}  # Fine-tune's, by pool
    for fold_index, fold in enumerate(folds):
        generators = pretrained = keys = None
        if spec.method is Method.SYNTHETIC:
            if make_generator is None:
                raise ValueError("the synthetic method needs a generator")
            pool = recordings.subset(fold.pool_ids)
            fitted = list(
                _fit_generators(
                    pool,
                    fold,
                    spec,
                    make_generator,
                    store,
                    result,
                    logger,
                    generator_config,
                    remote,
                )
            )
            generators = {intent: generator for intent, generator, _, _ in fitted}
            keys = {intent: key for intent, _, key, _ in fitted}
            train_chunks = {intent: chunks for intent, _, _, chunks in fitted}
            result.generator_keys[fold.name] = {
                intent.label: key for intent, key in keys.items() if key is not None
            }
        if spec.method is Method.FINETUNE:
            pretrained = pretrained_on.get(fold.pool_ids)
            if pretrained is None:
                pool, groups = _pretraining_windows(recordings.subset(fold.pool_ids), spec)
                pretrained = make_classifier().pretrain(pool.x, pool.y, groups)
                pretrained_on[fold.pool_ids] = pretrained
        for rec_index, rec_id in enumerate(fold.infer_ids):
            recording = recordings[rec_id]
            split = split_support_query(recording, spec.window, spec.support_seconds)
            query, pure = _query(recordings, fold, rec_id, split.query, spec)
            if query is None:
                generating.update(len(INTENTS))
                continue
            seed = spec.seed + 1000 * fold_index + rec_index
            synthetic = None
            if generators is not None:
                synthetic = synthesize(
                    recording, generators, spec.n_synthetic, spec.window.length,
                    spec.prompt_length, seed, store, keys, on_intent=generating.update,
                    support_seconds=spec.support_seconds,
                )  # fmt: skip
                if len(result.tstr) < spec.nrmse_recordings:
                    _record_quality(
                        recording, generators, keys, train_chunks, spec, seed, store, result
                    )
                    tstr = train_classifier(Method.SELF, make_classifier(), synthetic)
                    result.tstr.append(float(np.mean(tstr.predict(query.x) == query.y)))
                if "synthetic" not in result.examples:
                    real = single_intent_support(
                        recording, spec.window.length, spec.support_seconds
                    )
                    result.examples["synthetic"] = (recording.id, real, query, synthetic)
            classifier = train_classifier(
                spec.method, make_classifier(), split.support,
                pretrained=pretrained, synthetic=synthetic,
            )  # fmt: skip
            correct = classifier.predict(query.x) == query.y
            accuracy = float(np.mean(correct))
            rows.append(
                {
                    "fold": fold.name,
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
            progress(f"{fold.name} {recording.id}: accuracy {accuracy:.3f}")
    generating.close()
    if not rows:
        raise ScenarioError(
            f"query={spec.query}: no intent-inferral recording has a later recording of its"
            " subject and session to be scored on; the scenario needs two or more per session"
        )
    result.recordings = pd.DataFrame(rows, columns=RESULT_COLUMNS)
    return result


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
) -> Iterator[tuple[Intent, IntentGenerator, str | None, list[np.ndarray]]]:
    for intent in INTENTS:
        chunks = [c for r in train for c in intent_chunks(r, intent, spec.window.length + 1)]
        if not chunks:
            raise ValueError(
                f"fold {fold.name!r}: no {intent.label} chunk of {spec.window.length + 1}"
                " samples in its training recordings, so no generator can be trained"
            )
        generator = make_generator()
        provenance = {
            "scenario": fold.scenario,
            "fold": fold.name,
            "recordings": fold.pool_ids,
            "config": dict(config or {}),
        }
        curves = (
            logger(_metric_prefix(f"generator/{fold.name}/{intent.label}")) if logger else False
        )
        reused = fit_or_load(
            generator, chunks, intent, spec.seed, store, provenance, curves, remote
        )
        result.generators_reused += reused
        result.generators_trained += not reused
        trained_result = getattr(generator, "result", None)
        fresh = trained_result not in result.curves.values()  # a shared pool's model: once
        if isinstance(trained_result, TrainResult) and trained_result.val_losses and fresh:
            result.curves[f"{fold.name} {intent.label}"] = trained_result
        trained = isinstance(generator, TrainedGenerator)
        yield (
            intent,
            generator,
            reuse_key(generator, chunks, intent, spec.seed) if trained else None,
            chunks,
        )


def _metric_prefix(text: str) -> str:
    """MLflow metric names allow letters, digits and ``_ - . space : /`` only."""
    return re.sub(r"[^\w\-. :/]", "-", text)


def _pretraining_windows(train: RecordingSet, spec: CellSpec) -> tuple[Windows, np.ndarray]:
    """The fold's pre-training windows and each one's recording index (its group)."""
    pretrain_spec = WindowSpec(spec.window.length, spec.pretrain_stride, spec.window.single_intent)
    parts = [extract_windows(r, r.motions, pretrain_spec) for r in train]
    groups = np.repeat(np.arange(len(parts)), [len(p) for p in parts])
    return Windows.concatenate(parts, spec.window.length), groups


def _record_quality(
    recording, generators: Mapping[Intent, IntentGenerator], keys: Mapping[Intent, str | None],
    train_chunks: Mapping[Intent, list[np.ndarray]], spec: CellSpec, seed: int,
    store: GeneratorStore | None, result: CellResult,
) -> None:  # fmt: skip
    for intent, generator in generators.items():
        quality = continuation_quality(
            recording, intent, generator, train_chunks[intent], spec.window.length,
            spec.prompt_length, spec.nrmse_windows, seed, spec.quality_samples, store,
            keys.get(intent),
        )  # fmt: skip
        if quality is not None:
            result.quality.setdefault(intent.label, []).append(quality)
