"""Linear discriminant analysis on the flattened window (the paper's LDA baseline).

The window is rescaled to ``[-1, 1]`` and flattened to one ``L * 8`` vector (2048 for the paper's
256-step windows), then classified by scikit-learn's ``LinearDiscriminantAnalysis``. Two
solvers: ``shrinkage=None`` is scikit-learn's default ``svd`` solver without regularisation, as
in the paper (``classifier=lda_svd``); ``"auto"`` (``classifier=lda``, the benchmark's default)
or a fixed float is scikit-learn's ``lsqr`` LDA with Ledoit-Wolf / fixed shrinkage of the
within-class covariance, as myoelectric LDA is used in practice, solved by Cholesky
(:mod:`chatemg.classifiers.shrinkage`: the same model, faster on 2048 features).
Unregularised LDA on 2048 features is at its worst when the training set holds about as many
windows as features (the covariance is barely invertible and the discriminant fits noise),
which is where Fine-tune's pool and the synthetic method's support + synthetic sets sit;
shrinkage removes that peak, so comparisons between the methods do not hinge on the solver.
Features are ``float32`` (half the memory of float64 on 20k x 2048 pre-training sets).

*Fine-tune* for LDA (there is no gradient to follow): **mean-adaptive LDA**. A recording differs
from the pre-training recordings mostly by where the class means sit (electrode shift, a new
session or subject move and rescale the envelope), while a 2048-dimensional within-class
covariance cannot be estimated from ~200 support windows. So ``adapt`` keeps the pooled
within-class covariance of pre-training *and* support windows - each window centred on the mean
of its own recording and class (every pre-training recording, as ``pretrain``'s ``groups`` name
them, and the support set), so the shifts between recordings and subjects do not inflate it -
and takes
the class means and priors from the support set. ``mean_weight`` (``alpha``) blends them,
``mean_k = (1 - alpha) * pretrain_mean_k + alpha * support_mean_k`` (likewise the priors), in
the spirit of the covariate-shift adaptation of LDA class means in myoelectric control
(Vidovic et al., IEEE TNSRE 2016); the default ``1.0`` takes means and priors from the support
set alone. A class missing from the support set keeps its pre-training mean and prior.

It is implemented without touching scikit-learn's internals: every window is re-centred,
``x - mean(recording, class) + target_mean(class)``, and an ordinary LDA (same solver) is fitted on
these windows with the target priors; its class means are then exactly the target means and its
within-class scatter exactly the pooled per-recording one. ``pretrain`` therefore keeps the
pre-training windows (as given, e.g. int16: 80 MB for 20k windows of 256 x 8) and their groups.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from sklearn.discriminant_analysis import LinearDiscriminantAnalysis

from chatemg.classifiers.base import (
    N_CLASSES,
    IntentClassifier,
    expand_proba,
    flatten_scaled,
)
from chatemg.classifiers.shrinkage import ShrinkageLDA, cross_validated_shrinkage


@dataclass
class LDAClassifier(IntentClassifier):
    """scikit-learn LDA on the flattened scaled window; mean-adaptive *Fine-tune*.

    ``shrinkage`` ``None`` uses the unregularised ``svd`` solver (scikit-learn's default, the
    paper's); a float in ``(0, 1]`` or ``"auto"`` (Ledoit-Wolf) is the ``lsqr`` model with
    that shrinkage (:class:`~chatemg.classifiers.shrinkage.ShrinkageLDA`). ``mean_weight`` is
    the share of the support set in the adapted class means and priors (see module doc).
    ``seed`` is accepted for the common interface; LDA has no randomness.
    """

    shrinkage: float | Literal["auto", "cv"] | None = None
    mean_weight: float = 1.0
    seed: int = 0

    def __post_init__(self) -> None:
        super().__post_init__()
        if not 0.0 <= self.mean_weight <= 1.0:
            raise ValueError(f"mean_weight must lie in [0, 1], got {self.mean_weight}")
        shrinkage_ok = self.shrinkage in (None, "auto", "cv") or (
            isinstance(self.shrinkage, int | float) and 0.0 <= self.shrinkage <= 1.0
        )
        if not shrinkage_ok:
            raise ValueError(
                f"shrinkage must be None, 'auto', 'cv' or in [0, 1], got {self.shrinkage}"
            )
        self.model_: LinearDiscriminantAnalysis | ShrinkageLDA | None = None
        self.shrinkage_: float | None = None  # the cross-validated choice (shrinkage "cv")
        self._pre_x: np.ndarray | None = None
        self._pre_y: np.ndarray | None = None
        self._pre_groups: np.ndarray | None = None

    def _estimator(
        self, priors: np.ndarray | None = None
    ) -> LinearDiscriminantAnalysis | ShrinkageLDA:
        if self.shrinkage is None:
            return LinearDiscriminantAnalysis(solver="svd", priors=priors)
        return ShrinkageLDA(self.shrinkage_ if self.shrinkage == "cv" else self.shrinkage, priors)

    def _choose_shrinkage(self, features: np.ndarray, y: np.ndarray) -> None:
        """``shrinkage="cv"``: the shrinkage cross-validated on these (support) windows."""
        if self.shrinkage == "cv":
            self.shrinkage_ = cross_validated_shrinkage(features, y)

    def _features(self, x: np.ndarray) -> np.ndarray:
        """What the discriminant sees of windows ``(N, L, 8)``: here the flattened scaled
        window; :class:`~chatemg.classifiers.features.FeatureLDAClassifier` its features."""
        return flatten_scaled(x)

    def _fit(self, x: np.ndarray, y: np.ndarray) -> None:
        self._pre_x = self._pre_y = self._pre_groups = None
        features = self._features(x)
        self._choose_shrinkage(features, y)
        self.model_ = self._estimator().fit(features, y)

    def _pretrain(self, x: np.ndarray, y: np.ndarray, groups: np.ndarray) -> None:
        self._fit(x, y)
        self._pre_x, self._pre_y, self._pre_groups = x, y, groups

    def _adapt(self, x: np.ndarray, y: np.ndarray) -> None:
        pre, sup = self._features(self._pre_x), self._features(x)
        self._choose_shrinkage(sup, y)  # on the support set, before it is re-centred
        (pre_means, pre_priors), (sup_means, sup_priors) = (
            _class_stats(pre, self._pre_y),
            _class_stats(sup, y),
        )
        alpha = self.mean_weight
        target_means, priors = pre_means.copy(), pre_priors.copy()
        for k in range(N_CLASSES):
            if sup_priors[k] == 0:  # absent from the support set: keep pre-training's
                continue
            if pre_priors[k] == 0:  # absent from pre-training: the support set's alone
                target_means[k], priors[k] = sup_means[k], sup_priors[k]
            else:
                target_means[k] = (1 - alpha) * pre_means[k] + alpha * sup_means[k]
                priors[k] = (1 - alpha) * pre_priors[k] + alpha * sup_priors[k]
        _recentre(pre, self._pre_y, self._pre_groups, target_means)
        _recentre(sup, y, np.zeros(len(y)), target_means)
        features, labels = np.concatenate([pre, sup]), np.concatenate([self._pre_y, y])
        present = np.unique(labels)  # the estimator's classes_, in order
        self.model_ = self._estimator(priors[present] / priors[present].sum()).fit(features, labels)

    def _predict_proba(self, x: np.ndarray) -> np.ndarray:
        return expand_proba(self.model_.predict_proba(self._features(x)), self.model_.classes_)


def _recentre(
    features: np.ndarray, labels: np.ndarray, groups: np.ndarray, target_means: np.ndarray
) -> None:
    """In place: each (recording, class) block of windows moved onto the class's target mean."""
    for group in np.unique(groups):
        in_group = groups == group
        for k in np.unique(labels[in_group]):
            rows = in_group & (labels == k)
            features[rows] += target_means[k] - features[rows].mean(axis=0)


def _class_stats(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-intent means ``(3, D)`` (NaN rows for absent intents) and priors ``(3,)``."""
    means = np.full((N_CLASSES, x.shape[1]), np.nan, dtype=x.dtype)
    counts = np.bincount(y, minlength=N_CLASSES).astype(np.float64)
    for k in np.flatnonzero(counts):
        means[k] = x[y == k].mean(axis=0)
    return means, counts / counts.sum()
