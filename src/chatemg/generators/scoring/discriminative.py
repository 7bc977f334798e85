"""Can a classifier tell generated steps from real ones? A discriminative score that ranks.

The score (TimeGAN's "discriminative score", made to rank generators; docs/method.md section 8)
is the cross-validated accuracy of a non-linear classifier telling real windows from
synthetic ones, read on the generated steps only (after the prompt), beside the same score for
two halves of the real windows (:func:`discriminative_floor`, near 0.5 when nothing is wrong
with the procedure). 0.5 = indistinguishable, 1.0 = always told apart. What it takes to rank:

- **Enough windows.** A held-out split of ~10 + 10 windows saturates (it told ChatEMG and
  jitter alike from real windows almost always; benchmarks/discriminative.md): every window the
  caller has is used, in 5-fold stratified cross-validation, each one predicted once by a model
  that never saw it.
- **Features that see what differs.** The per-channel features myoelectric control uses
  (Hudgins et al. 1993): mean absolute value, waveform length, zero crossings and slope-sign
  changes (:func:`control_features`), plus the raw generated steps (subsampled), for a random
  forest, which needs no scaling and finds thresholds and interactions a linear model cannot.
- **Equal classes.** The larger set is subsampled to the smaller (seeded), so chance is 0.5.
- **Folds that do not leak.** Windows of one recording share its levels; given the recording
  each window comes from, every fold holds out whole recordings, so a window is never scored
  by a neighbour of its own class.
- **An interval.** A Wilson 95 % interval over the pooled out-of-fold predictions
  (:class:`Discrimination`); the reason for it rather than a t interval over the 5 folds'
  accuracies is on :func:`discriminative_accuracy`.

Windows are ``(N, T, 8)`` integers 0..999, as everywhere in
:mod:`chatemg.generators.scoring.scores`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.stats import binomtest
from sklearn.ensemble import RandomForestClassifier
from sklearn.model_selection import StratifiedGroupKFold, StratifiedKFold, cross_val_predict

from chatemg.recording import VALUE_MAX

#: Folds of the cross-validation (each class needs at least this many windows).
FOLDS = 5
#: Trees of the forest: on a few hundred windows 50 take half the time of 100 and score a few
#: points below them where the sets are hard to tell apart (random walks of two step sizes:
#: benchmarks/discriminative.md); every generator and baseline of a cell gets the same forest.
TREES = 50
#: A zero crossing or slope-sign change counts only where the step it rests on is at least this
#: many values (of 0..999): an integer envelope wobbles by +-1 from rounding, which is not a
#: swing of the signal. 2 is the smallest threshold that ignores that wobble.
THRESHOLD = 2.0
#: At most this many raw generated steps per channel are features (evenly subsampled): the
#: summary features carry the detail, the raw steps the shape, and a median-filtered envelope
#: changes little between neighbouring steps.
RAW_STEPS = 32


@dataclass(frozen=True)
class Discrimination:
    """Cross-validated accuracy of telling two sets apart, with its Wilson 95 % interval.

    ``n`` windows were classified (half from each set); 0.5 = indistinguishable.
    """

    accuracy: float
    ci_low: float
    ci_high: float
    n: int


def control_features(
    windows: np.ndarray, prompt_length: int, threshold: float = THRESHOLD
) -> np.ndarray:
    """Per channel, on the generated steps ``prompt_length ..``: ``(N, 4 * C + raw)`` features.

    On the envelope with its mean over the generated steps removed (the raw steps carry the
    level; an envelope is positive and would never cross zero): mean absolute value (the
    spread), waveform length (mean absolute one-step change), zero crossings and slope-sign
    changes (per step, each counted only where the step is at least ``threshold`` values),
    then the raw generated steps / 999, subsampled to at most :data:`RAW_STEPS` per channel.
    """
    x = np.asarray(windows, dtype=np.float64)
    if x.ndim != 3 or not 0 <= prompt_length < x.shape[1] - 2:
        raise ValueError(
            f"need (N, T, C) windows with three or more steps after prompt_length, got"
            f" {x.shape} and prompt_length {prompt_length}"
        )
    generated = x[:, prompt_length:]  # in values, as the threshold is
    centred = generated - generated.mean(axis=1, keepdims=True)
    step = np.diff(generated, axis=1)
    big = np.abs(step) >= threshold
    crossings = (centred[:, :-1] * centred[:, 1:] < 0) & big
    turns = (step[:, :-1] * step[:, 1:] < 0) & big[:, :-1] & big[:, 1:]
    every = -(-generated.shape[1] // RAW_STEPS)
    raw = generated[:, ::every].reshape(len(x), -1) / VALUE_MAX
    summary = [
        np.abs(centred).mean(axis=1) / VALUE_MAX,
        np.abs(step).mean(axis=1) / VALUE_MAX,
        crossings.mean(axis=1),
        turns.mean(axis=1),
    ]
    return np.concatenate([*summary, raw], axis=1)


def scorable(pairs: np.ndarray) -> bool:
    """Whether ``pairs[g]`` real and synthetic windows in each group ``g`` are enough for the
    cross-validation: :data:`FOLDS` in one group, or any in two or more groups."""
    present = np.asarray(pairs)[np.asarray(pairs) > 0]
    return len(present) >= 2 or (len(present) == 1 and present[0] >= FOLDS)


def discriminative_accuracy(
    real: np.ndarray,
    synthetic: np.ndarray,
    prompt_length: int,
    seed: int,
    real_groups: np.ndarray | None = None,
    synthetic_groups: np.ndarray | None = None,
) -> Discrimination:
    """How well a random forest on :func:`control_features` tells ``real`` from ``synthetic``.

    Within each group the larger set is subsampled to the smaller one's size (seeded), so
    chance is 0.5 and the group says nothing of the class; every window is then predicted
    once, out of fold, in stratified cross-validation (forest, draws and folds seeded by
    ``seed``: the same windows and seed give the same number). Without groups the folds are
    :data:`FOLDS` random parts of the windows. With groups (say the recording each window comes
    from) a group's windows stay in one fold (:data:`FOLDS` folds, fewer if there are fewer
    groups): windows of one recording share its levels, and a forest that has seen a window's
    neighbour of the same class scores it by the neighbour rather than by what real and
    synthetic windows differ in (on the simulator, random folds put the floor far below 0.5:
    benchmarks/discriminative.md).

    The interval is Wilson's over the pooled out-of-fold predictions, not a t interval over the
    folds' accuracies: the pooled predictions give all ``n`` trials to the binomial count,
    where 5 folds give a t interval 4 degrees of freedom (its quantile 2.78) and a variance
    that K-fold cross-validation cannot estimate without bias (Bengio & Grandvalet 2004); and
    Wilson's keeps its coverage at a few dozen windows and near 1.0, where a Wald interval
    shrinks to nothing. It counts the test windows' variation only (the folds' models share
    training windows), so read it as the interval of this classifier's accuracy on these
    windows.
    """
    rng = np.random.default_rng(seed)
    real_groups = np.zeros(len(real), int) if real_groups is None else np.asarray(real_groups)
    synthetic_groups = (
        np.zeros(len(synthetic), int) if synthetic_groups is None else np.asarray(synthetic_groups)
    )
    kept_real, kept_synthetic = [], []
    for group in np.unique(np.concatenate([real_groups, synthetic_groups])):
        mine_real = np.flatnonzero(real_groups == group)
        mine_synthetic = np.flatnonzero(synthetic_groups == group)
        n = min(len(mine_real), len(mine_synthetic))
        kept_real.append(np.sort(rng.permutation(mine_real)[:n]))
        kept_synthetic.append(np.sort(rng.permutation(mine_synthetic)[:n]))
    picked_real, picked_synthetic = np.concatenate(kept_real), np.concatenate(kept_synthetic)
    n = len(picked_real)
    if not scorable(np.array([len(k) for k in kept_real])):
        raise ValueError(
            f"need >= {FOLDS} real and synthetic windows (or some in each of two groups), got"
            f" {len(real)} and {len(synthetic)} of which {n} pair up within their groups"
        )
    x = np.concatenate(
        [
            control_features(np.asarray(real)[picked_real], prompt_length),
            control_features(np.asarray(synthetic)[picked_synthetic], prompt_length),
        ]
    )
    y = np.repeat([0, 1], n)
    groups = np.concatenate([real_groups[picked_real], synthetic_groups[picked_synthetic]])
    n_groups = len(np.unique(groups))
    folds = (
        StratifiedKFold(FOLDS, shuffle=True, random_state=seed)
        if n_groups == 1
        else StratifiedGroupKFold(min(FOLDS, n_groups), shuffle=True, random_state=seed)
    )
    forest = RandomForestClassifier(n_estimators=TREES, random_state=seed, n_jobs=1)
    predicted = cross_val_predict(forest, x, y, groups=groups if n_groups > 1 else None, cv=folds)
    correct = int((predicted == y).sum())
    interval = binomtest(correct, 2 * n).proportion_ci(0.95, method="wilson")
    return Discrimination(correct / (2 * n), float(interval.low), float(interval.high), 2 * n)


def discriminative_floor(
    real: np.ndarray, prompt_length: int, seed: int, groups: np.ndarray | None = None
) -> Discrimination:
    """:func:`discriminative_accuracy` of two random halves of ``real`` (seeded; halves of each
    group with ``groups``, an odd window out left out): what the score reads when nothing tells
    the sets apart. About 0.5, more often a little below than above: cross-validated accuracy
    on sets that cannot be told apart is biased low (random walks:
    benchmarks/discriminative.md).

    A floor far from 0.5 says the folds leak (a window's neighbour or near-copy on the other
    side of a fold), and a generator's score means little until that is fixed.
    """
    rng = np.random.default_rng(seed)
    groups = np.zeros(len(real), int) if groups is None else np.asarray(groups)
    halves: tuple[list[np.ndarray], list[np.ndarray]] = ([], [])
    for group in np.unique(groups):
        mine = rng.permutation(np.flatnonzero(groups == group))
        half = len(mine) // 2
        halves[0].append(np.sort(mine[:half]))
        halves[1].append(np.sort(mine[half : 2 * half]))
    first, second = (np.concatenate(h) for h in halves)
    real = np.asarray(real)
    return discriminative_accuracy(
        real[first], real[second], prompt_length, seed, groups[first], groups[second]
    )
