"""One benchmark cell - (scenario, method, generator, classifier) - over all its folds.

The cell's method (:mod:`chatemg.bench.methods`) first prepares what it needs (the synthetic
method fits or loads its generators on each fold's pool and makes their windows), then every
intent-inferral recording of every fold is split into support and query, the method trains the
recording's classifier and it is scored on the query windows. The result is one row per
recording, which is all the statistics and reports need: ``accuracy`` over every query window
(the paper's number) and ``accuracy_pure`` over the single-intent ones (NaN if it has none),
so that a method trained on single-intent windows (synthetic ones all are) is also read on the
windows that match them, each beside its ``balanced_`` twin, the mean per-intent recall
(CIIL's queries are 46 / 8 / 46 % relax / open / close: a classifier that never says "open"
loses 8 points of accuracy but a third of balanced accuracy); the synthetic method adds, per
recording, the query accuracy of its controls ``tstr`` (trained on N synthetic windows) and
``trtr`` (on N real support windows, the same N; NaN for the other methods), and per cell its
generators' quality, discriminative score, reuse counts and training curves. Each control is
also scored on the single-intent query windows (``<control>_pure``); under the oracle split
(:attr:`QueryMode.ORACLE_SPLIT`) the synthetic method adds ``tstr_real``, trained on N real
windows of the recording's held-out part: TSTR's reference that single-intent windows can reach.

On continuous recordings (one span: the simulator, the authors' CSV format; not the public
datasets' recordings stitched from per-gesture files) each recording also gets what a patient
feels (:data:`FELT`, :mod:`chatemg.session.patient_metrics`): the stretch its query windows
were cut from is replayed as a live loop would see it (its causal envelope,
:func:`~chatemg.data.causal.streamed_envelope`: no step looks ahead) through its classifier,
the cell's controller (``spec.controller``: confidence rejection, a majority vote) and the
orthosis rule, predicting every ``stream_every`` steps from the stretch's first full window on;
NaN for the others.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd
from numpy.lib.stride_tricks import sliding_window_view

from chatemg.bench.spec import Cell, CellSpec, GeneratorSide, QueryMode, ScoredRecording
from chatemg.classifiers import IntentClassifier
from chatemg.data.causal import streamed_envelope
from chatemg.errors import ScenarioError
from chatemg.generators import TrainResult
from chatemg.protocol.scenarios import Fold
from chatemg.protocol.splits import oracle_split, query_regions, split_support_query
from chatemg.protocol.windows import Windows, WindowSpec, extract_windows, single_intent_mask
from chatemg.recording import Interval, Recording, RecordingSet
from chatemg.session.controller import DIRECT, Controller
from chatemg.session.patient_metrics import (
    NAN_SUMMARY,
    PatientMetrics,
    orthosis_states,
    patient_metrics,
)
from chatemg.synthesis import DiscriminativeQuality, Quality

#: What a patient feels, per recording (continuous recordings only; NaN for the others).
FELT = tuple(NAN_SUMMARY)
RESULT_COLUMNS = (
    "fold", "subject", "session", "condition", "recording", "n_support", "n_synthetic",
    "n_query", "accuracy", "balanced_accuracy", "n_query_pure", "accuracy_pure",
    "balanced_accuracy_pure", "tstr", "trtr", "tstr_real", "tstr_pure", "trtr_pure",
    "tstr_real_pure", *FELT,
)  # fmt: skip
#: Why a query mode found no recording to score, by mode (same_recording always has one: the
#: split refuses a recording without a query).
NOTHING_TO_SCORE = {
    "later_recordings": "no intent-inferral recording has a later recording of its subject and"
    " session to be scored on; the scenario needs two or more per session",
    "oracle_split": "no intent-inferral recording has two or more motions after its support"
    " motion, so none can hold part of its query out for the oracle",
    "later_oracle": "no intent-inferral recording has two or more later recordings of its"
    " subject and session (one held out for the oracle, the others scored)",
}
NO_RECORDINGS = "the scenario names no intent-inferral recording"
#: The stride of the oracle's pool of real windows: every single-intent window of the held-out
#: part, so that it holds as many per intent as the synthetic method adds where it can.
ORACLE_STRIDE = 1


@dataclass
class CellResult:
    """Per-recording accuracies and, for the synthetic method, generator quality per intent:
    ``quality`` per scored recording, ``discrimination`` once for the cell."""

    recordings: pd.DataFrame
    quality: dict[str, list[Quality]] = field(default_factory=dict)
    discrimination: dict[str, DiscriminativeQuality] = field(default_factory=dict)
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
    generators: GeneratorSide | None = None,
    progress: Callable[[str], None] = lambda _: None,
) -> CellResult:
    """Evaluate the cell on every intent-inferral recording of every fold (see module doc).

    ``generators`` is how the synthetic method gets its generators (other methods ignore it).
    With its store, the synthetic method first makes every model, synthetic window and
    quality continuation the cell needs, each one no other job is making before the busy ones,
    then the classifiers are trained and scored in order: two jobs of one scenario (say its
    LDA and RF cells) share the generators' training and sampling instead of one waiting for
    the other. The numbers do not depend on who made what.
    """
    scored = list(scored_recordings(recordings, folds, spec))
    if not scored:
        why = NOTHING_TO_SCORE.get(spec.query, NO_RECORDINGS)
        raise ScenarioError(f"query={spec.query}: {why}")
    method = spec.method(Cell(recordings, folds, spec, make_classifier, generators))
    prepared = method.prepare(scored)
    result = CellResult(
        pd.DataFrame(columns=RESULT_COLUMNS),
        generators_reused=prepared.generators_reused,
        generators_trained=prepared.generators_trained,
        generator_keys={fold: dict(keys) for fold, keys in prepared.generator_keys.items()},
        curves=dict(prepared.curves),
    )
    rows = []
    for item in scored:
        recording, query, pure = item.recording, item.query, item.pure
        trained = method.train(item)
        for label, score in trained.quality.items():
            result.quality.setdefault(label, []).append(score)
        if trained.example is not None and "synthetic" not in result.examples:
            result.examples["synthetic"] = trained.example
        predicted = trained.classifier.predict(query.x)
        correct = predicted == query.y
        accuracy = float(np.mean(correct))
        controls = {}
        for name, control in trained.controls.items():
            hits = control.predict(query.x) == query.y
            controls[name] = float(np.mean(hits))
            controls[f"{name}_pure"] = float(np.mean(hits[pure])) if pure.any() else np.nan
        rows.append(
            {
                "fold": item.fold.name,
                "subject": recording.subject,
                "session": recording.session,
                "condition": recording.condition,
                "recording": recording.id,
                "n_support": len(item.split.support),
                "n_synthetic": trained.n_synthetic,
                "n_query": len(query),
                "accuracy": accuracy,
                "balanced_accuracy": balanced_accuracy(query.y, predicted),
                "n_query_pure": int(pure.sum()),
                "accuracy_pure": float(np.mean(correct[pure])) if pure.any() else np.nan,
                "balanced_accuracy_pure": balanced_accuracy(query.y[pure], predicted[pure]),
            }
            | controls  # the method's TSTR, TRTR (and real), if it has them; NaN otherwise
            | felt(
                trained.classifier,
                item.streams,
                spec.window.length,
                spec.stream_every,
                spec.controller,
            )
        )
        progress(f"{item.fold.name} {recording.id}: accuracy {accuracy:.3f}")
    result.discrimination = method.finish()
    result.recordings = pd.DataFrame(rows, columns=RESULT_COLUMNS)
    return result


def felt(
    classifier: IntentClassifier,
    streams: tuple[tuple[Recording, Interval], ...],
    length: int,
    every: int,
    controller: Controller = DIRECT,
) -> dict[str, float]:
    """What a patient feels over ``streams`` (pooled), each replayed causally through
    ``classifier``, ``controller`` and the orthosis rule as the default
    :func:`chatemg.session.stream.replay` of ``chatemg-infer`` does (a window ending at every
    ``every``-th step, from the first full one); NaN each without a stream a live loop could
    have seen."""
    parts = []
    for recording, (start, stop) in streams:
        streamed = streamed_envelope(recording)
        if streamed is None or stop - start < length:
            continue
        envelope, labels = streamed[start:stop], recording.labels[start:stop]
        ends = np.arange(length - 1, len(envelope), every)
        windows = sliding_window_view(envelope, length, axis=0)[ends - (length - 1)]
        probabilities = classifier.predict_proba(windows.transpose(0, 2, 1))  # (n, L, 8)
        decisions = controller.decide(probabilities)
        parts.append(
            patient_metrics(
                labels,
                ends,
                orthosis_states(decisions),
                decisions=decisions,
                rejecting=controller.rejects,
            )
        )
    if not parts:
        return dict(NAN_SUMMARY)
    return PatientMetrics.pool(parts).summary()


def continuous(recording: Recording) -> bool:
    """Whether the recording is one continuous capture (a single span), so that a replay of
    it is what a device streamed; stitched files have a span per motion or per file."""
    return recording.spans == ((0, recording.n_samples),)


def _streams(pieces: list[tuple[Recording, tuple[Interval, ...]]]) -> tuple:
    """Each recording's query regions as one stretch, first start to last stop; none at all
    unless every recording is continuous."""
    if not pieces or not all(continuous(r) for r, _ in pieces):
        return ()
    return tuple((r, (regions[0][0], regions[-1][1])) for r, regions in pieces if regions)


def balanced_accuracy(truth: np.ndarray, predicted: np.ndarray) -> float:
    """Mean recall over the intents present in ``truth`` (sklearn's ``balanced_accuracy_score``
    without its warning for predicted intents the truth lacks; NaN where there are no
    windows): every intent the query holds weighs the same, whatever its share of the windows."""
    if len(truth) == 0:
        return float("nan")
    return float(np.mean([np.mean(predicted[truth == c] == c) for c in np.unique(truth)]))


def scored_recordings(
    recordings: RecordingSet, folds: list[Fold], spec: CellSpec
) -> Iterator[ScoredRecording]:
    """Every recording with something to be scored on, in fold order; the first
    ``nrmse_recordings`` of them also score the generators."""
    n_scored = 0
    for fold_index, fold in enumerate(folds):
        for rec_index, rec_id in enumerate(fold.infer_ids):
            recording = recordings[rec_id]
            split = split_support_query(recording, spec.window, spec.support_seconds)
            extra = None
            if spec.query is QueryMode.ORACLE_SPLIT:
                query, pure, extra = _oracle_query(recording, spec.window)
                cut = oracle_split(recording)
                pieces = [(recording, cut.test)] if cut is not None else []
            elif spec.query is QueryMode.LATER_ORACLE:
                query, pure, extra, pieces = _later_oracle_query(recordings, fold, rec_id, spec)
            else:
                query, pure = _query(recordings, fold, rec_id, split.query, spec)
                pieces = _query_pieces(recordings, fold, rec_id, spec)
            if query is None:
                continue
            yield ScoredRecording(
                n_scored, fold, recording, split, query, pure,
                seed=spec.seed + 1000 * fold_index + rec_index,
                scores_generators=n_scored < spec.nrmse_recordings, extra=extra,
                streams=_streams(pieces),
            )  # fmt: skip
            n_scored += 1


def _oracle_query(
    recording: Recording, window: WindowSpec
) -> tuple[Windows | None, np.ndarray, Windows | None]:
    """The oracle split's query (the later part's windows), which of them hold one intent, and
    the held-out part's single-intent windows at :data:`ORACLE_STRIDE` (Nones: no split)."""
    split = oracle_split(recording)
    if split is None:
        return None, np.zeros(0, dtype=bool), None
    query = extract_windows(recording, split.test, window)
    extra = _oracle_pool(recording, split.extra, window)
    return query, single_intent_mask(recording, query), extra


def _later_oracle_query(
    recordings: RecordingSet, fold: Fold, rec_id: str, spec: CellSpec
) -> tuple[Windows | None, np.ndarray, Windows | None, list]:
    """The new session's oracle split: the first later recording held out (its single-intent
    windows are the oracle's), the query cut from the others, and where it came from; Nones
    where fewer than two later recordings exist."""
    later = _later(recordings, fold, rec_id)
    if len(later) < 2:
        return None, np.zeros(0, dtype=bool), None, []
    held, scored = later[0], later[1:]
    query, pure = _scored_on(scored, spec.window)
    pieces = [(r, r.motions) for r in scored]
    return query, pure, _oracle_pool(held, held.motions, spec.window), pieces


def _oracle_pool(
    recording: Recording, regions: tuple[Interval, ...], window: WindowSpec
) -> Windows:
    """The oracle's real windows from ``regions`` of ``recording``: every single-intent window
    at :data:`ORACLE_STRIDE`."""
    return extract_windows(recording, regions, WindowSpec(window.length, ORACLE_STRIDE, True))


def _later(recordings: RecordingSet, fold: Fold, rec_id: str) -> list[Recording]:
    """The fold's intent-inferral recordings after ``rec_id`` of its subject and session."""
    this = recordings[rec_id]
    ids = list(fold.infer_ids)
    return [
        recordings[i]
        for i in ids[ids.index(rec_id) + 1 :]
        if (recordings[i].subject, recordings[i].session) == (this.subject, this.session)
    ]


def _query_pieces(
    recordings: RecordingSet, fold: Fold, rec_id: str, spec: CellSpec
) -> list[tuple[Recording, tuple[Interval, ...]]]:
    """Where the query windows of :func:`_query` come from: (recording, its regions)."""
    if spec.query is QueryMode.SAME_RECORDING:
        return [(recordings[rec_id], query_regions(recordings[rec_id]))]
    return [(r, r.motions) for r in _later(recordings, fold, rec_id)]


def _query(
    recordings: RecordingSet, fold: Fold, rec_id: str, same: Windows, spec: CellSpec
) -> tuple[Windows | None, np.ndarray]:
    """The windows a recording's classifier is scored on (None: nothing to score it on), and
    which of them hold a single intent."""
    this = recordings[rec_id]
    if spec.query is QueryMode.SAME_RECORDING:
        return same, single_intent_mask(this, same)
    later = _later(recordings, fold, rec_id)
    if not later:
        return None, np.zeros(0, dtype=bool)
    return _scored_on(later, spec.window)


def _scored_on(later: list[Recording], window: WindowSpec) -> tuple[Windows, np.ndarray]:
    """The windows of every motion of ``later`` recordings, and which hold a single intent."""
    parts = [extract_windows(r, r.motions, window) for r in later]
    pure = np.concatenate([single_intent_mask(r, p) for r, p in zip(later, parts, strict=True)])
    return Windows.concatenate(parts, window.length), pure
