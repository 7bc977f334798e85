"""Adaptation scenarios as data: which recordings train the generators, which are new.

A scenario is two metadata filters over a :class:`RecordingSet` - ``train`` (the generators'
training recordings, also Fine-tune's pre-training data) and ``infer`` (the intent-inferral
recordings, each split into support and query) - and optionally leave-one-subject-out folds.
Every fold is checked: no recording is in both sets, and a held-out subject is never in its
fold's training pool.

The generators' training pool of a fold is ``Fold.generator_ids``. With
``generator_pool="per_fold"`` it is the fold's training recordings (a leave-one-subject-out
fold trains its own generators on everyone but its subject). With ``"shared"`` (the default)
it is the training recordings of every subject no fold evaluates: the folds' generator
training data then differ in nothing, so one set of generators serves them all, and the check
proves that no evaluated subject's recording is in that pool. A scenario that evaluates every
subject has no such pool and trains per fold; without subject folds both are the one fold's
training recordings.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from chatemg.errors import ScenarioError
from chatemg.recording import RecordingSet

POOLS = ("shared", "per_fold")


@dataclass(frozen=True)
class ScenarioSpec:
    """A scenario over one dataset's metadata (see module doc).

    ``held_out_subjects`` names the subjects adapted to: the folds of a leave-one-subject-out
    scenario, or, otherwise, the subjects whose ``infer`` recordings are used (all if None);
    ``max_infer_per_subject`` keeps the first N of each subject's intent-inferral recordings.
    """

    name: str
    train: Mapping[str, Any] = field(default_factory=dict)
    infer: Mapping[str, Any] = field(default_factory=dict)
    leave_one_subject_out: bool = False
    held_out_subjects: tuple[str, ...] | None = None
    max_infer_per_subject: int | None = None
    generator_pool: str = "shared"  # or "per_fold" (see module doc)

    def __post_init__(self) -> None:
        if self.held_out_subjects is not None:  # configs deliver lists
            object.__setattr__(self, "held_out_subjects", tuple(self.held_out_subjects))
        if self.generator_pool not in POOLS:
            raise ScenarioError(
                f"scenario {self.name!r}: generator_pool must be one of {', '.join(POOLS)},"
                f" got {self.generator_pool!r}"
            )


@dataclass(frozen=True)
class Fold:
    """One train/infer partition of a scenario."""

    scenario: str
    name: str
    train_ids: tuple[str, ...]
    infer_ids: tuple[str, ...]
    held_out_subject: str | None = None
    generator_ids: tuple[str, ...] = ()  # the generators' pool; () = train_ids

    @property
    def pool_ids(self) -> tuple[str, ...]:
        """The recordings the fold's generators train on (see module doc)."""
        return self.generator_ids or self.train_ids


def make_folds(recordings: RecordingSet, spec: ScenarioSpec) -> list[Fold]:
    """The folds of ``spec`` over ``recordings``, validated (see module doc)."""
    train = _select(recordings, spec, "train")
    infer = _select(recordings, spec, "infer")
    if not spec.leave_one_subject_out:
        if spec.held_out_subjects is not None:
            infer = infer.select(subject=list(_held_out_subjects(infer, spec)))
        folds = [Fold(spec.name, "all", train.ids, _capped(infer, spec).ids)]
    else:
        subjects = _held_out_subjects(infer, spec)
        shared = tuple(r.id for r in train if r.subject not in subjects)
        folds = [
            Fold(
                spec.name,
                f"subject={subject}",
                tuple(r.id for r in train if r.subject != subject),
                _capped(infer.select(subject=subject), spec).ids,
                held_out_subject=subject,
                generator_ids=shared if spec.generator_pool == "shared" else (),
            )
            for subject in subjects
        ]
    evaluated = {f.held_out_subject for f in folds if f.held_out_subject is not None}
    for fold in folds:
        check_fold(recordings, spec, fold, evaluated)
    return folds


def _select(recordings: RecordingSet, spec: ScenarioSpec, role: str) -> RecordingSet:
    filters = dict(getattr(spec, role))
    try:
        chosen = recordings.select(**filters)
    except KeyError as exc:
        raise ScenarioError(f"scenario {spec.name!r}: {role} filter: {exc.args[0]}") from None
    if not len(chosen):
        available = {
            column: sorted(recordings.description[column].astype(str).unique())[:10]
            for column in filters
        }
        raise ScenarioError(
            f"scenario {spec.name!r}: no recording matches the {role} filter {filters}"
            f" (the data have {available})"
        )
    return chosen


def _held_out_subjects(infer: RecordingSet, spec: ScenarioSpec) -> list[str]:
    present = list(dict.fromkeys(r.subject for r in infer))
    if spec.held_out_subjects is None:
        return present
    unknown = [s for s in spec.held_out_subjects if s not in present]
    if unknown:
        raise ScenarioError(
            f"scenario {spec.name!r}: held-out subject(s) {unknown} have no intent-inferral"
            f" recording (subjects: {present[:10]})"
        )
    return list(spec.held_out_subjects)


def _capped(infer: RecordingSet, spec: ScenarioSpec) -> RecordingSet:
    """At most ``max_infer_per_subject`` recordings per subject, the first in data order."""
    if spec.max_infer_per_subject is None:
        return infer
    kept: dict[str, int] = {}
    ids = []
    for recording in infer:
        if kept.get(recording.subject, 0) < spec.max_infer_per_subject:
            kept[recording.subject] = kept.get(recording.subject, 0) + 1
            ids.append(recording.id)
    return infer.subset(ids)


def check_fold(
    recordings: RecordingSet, spec: ScenarioSpec, fold: Fold, evaluated: set[str]
) -> None:
    """A fold's partition is sound; ``evaluated`` are the subjects some fold adapts to."""
    where = f"scenario {spec.name!r}, fold {fold.name!r}"
    if not fold.train_ids or not fold.pool_ids:
        raise ScenarioError(f"{where}: no generator-training recording is left")
    if not fold.infer_ids:
        raise ScenarioError(f"{where}: no intent-inferral recording")
    both = set(fold.train_ids) & set(fold.infer_ids)
    if both:
        raise ScenarioError(
            f"{where}: {len(both)} recording(s) selected for both training and inferral,"
            f" e.g. {sorted(both)[0]!r}; make the train and infer filters disjoint"
        )
    if fold.held_out_subject is not None and any(
        recordings[i].subject == fold.held_out_subject for i in fold.train_ids
    ):
        raise ScenarioError(f"{where}: the held-out subject is in the training pool")
    leaked = sorted({recordings[i].subject for i in fold.pool_ids} & evaluated)
    if fold.generator_ids and leaked:
        raise ScenarioError(
            f"{where}: the shared generator pool holds evaluated subject {leaked[0]!r}"
        )
    single = [i for i in fold.infer_ids if recordings[i].n_motions < 2]
    if single:
        raise ScenarioError(
            f"{where}: intent-inferral recording {single[0]!r} has one motion, so no query set"
        )
