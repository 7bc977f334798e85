"""Where generator recipes are chosen: a validation split of a scenario's training pool.

A recipe choice (momentum reach, temperature, training steps) scored on the recordings the
reports score would tune the method on its own test set. So choices are made on the
generators' training pool alone (docs/method.md section 8, "Choosing a recipe"): a seeded
quarter of the pool's subjects is held out, the generators are fitted on the other subjects'
pool recordings, and the candidates are scored on the held-out subjects' pool recordings. No
intent-inferral recording is read, whatever the scenario.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from chatemg.errors import ScenarioError
from chatemg.protocol.scenarios import Fold
from chatemg.recording import RecordingSet

#: The share of the pool's subjects held out for validation (at least one subject).
VALIDATION_FRACTION = 0.25


@dataclass(frozen=True)
class ValidationSplit:
    """The pool's recordings to fit on and to score on, and the subjects scored."""

    fit: RecordingSet
    validation: RecordingSet
    subjects: tuple[str, ...]


def validation_split(
    recordings: RecordingSet, folds: list[Fold], seed: int, fraction: float = VALIDATION_FRACTION
) -> ValidationSplit:
    """Split the folds' generator pool by subject: ``fraction`` of its subjects (seeded, at
    least one) are the validation subjects. The pool is every fold's, less any recording some
    fold infers on (a leave-one-subject-out fold's pool holds the other folds' subjects);
    refused where that leaves fewer than two subjects."""
    infer_ids = {i for fold in folds for i in fold.infer_ids}
    pooled = dict.fromkeys(i for fold in folds for i in fold.pool_ids)
    pool = recordings.subset(i for i in pooled if i not in infer_ids)
    subjects = sorted({r.subject for r in pool})
    if len(subjects) < 2:
        raise ScenarioError(
            f"the generator pool holds {len(subjects)} subject(s) with no intent-inferral"
            " recording: a validation split needs two (hold some subjects out of the"
            " evaluation, scenario.spec.held_out_subjects)"
        )
    n = max(1, round(fraction * len(subjects)))
    held = tuple(sorted(np.random.default_rng(seed).permutation(subjects)[:n].tolist()))
    fit = [r.id for r in pool if r.subject not in held]
    validation = [r.id for r in pool if r.subject in held]
    return ValidationSplit(recordings.subset(fit), recordings.subset(validation), held)
