"""Linear discriminant analysis on the flattened window (the paper's LDA baseline).

The window is rescaled to ``[-1, 1]`` and flattened to one ``L * 8`` vector (2048 for the paper's
256-step windows), then classified by scikit-learn's ``LinearDiscriminantAnalysis`` with its
default ``svd`` solver, as in the paper; ``shrinkage`` switches to the ``lsqr`` solver with
Ledoit-Wolf (``"auto"``) or fixed shrinkage. Features are ``float32`` (half the memory of
float64 on 20k x 2048 pre-training sets; scikit-learn's LDA keeps the dtype).

*Fine-tune* for LDA (there is no gradient to follow): **mean-adaptive LDA**. A recording differs
from the pre-training recordings mostly by where the class means sit (electrode shift, a new
session or subject move and rescale the envelope), while a 2048-dimensional within-class
covariance cannot be estimated from ~200 support windows. So ``adapt`` keeps the pooled
within-class covariance of pre-training *and* support windows - each window centred on the mean
of its own source and class, so the shift between the sources does not inflate it - and takes
the class means and priors from the support set. ``mean_weight`` (``alpha``) blends them,
``mean_k = (1 - alpha) * pretrain_mean_k + alpha * support_mean_k`` (likewise the priors), in
the spirit of the covariate-shift adaptation of LDA class means in myoelectric control
(Vidovic et al., IEEE TNSRE 2016); the default ``1.0`` takes means and priors from the support
set alone. A class missing from the support set keeps its pre-training mean and prior.

It is implemented without touching scikit-learn's internals: every window is re-centred,
``x - mean(source, class) + target_mean(class)``, and an ordinary LDA (same solver) is fitted on
these windows with the target priors; its class means are then exactly the target means and its
within-class scatter exactly the pooled one. ``pretrain`` therefore keeps the pre-training
windows (as given, e.g. int16: 80 MB for 20k windows of 256 x 8).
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


@dataclass
class LDAClassifier(IntentClassifier):
    """scikit-learn LDA on the flattened scaled window; mean-adaptive *Fine-tune*.

    ``shrinkage`` ``None`` uses the ``svd`` solver (scikit-learn's default, the paper's);
    a float in ``[0, 1]`` or ``"auto"`` uses ``lsqr`` with that shrinkage. ``mean_weight`` is
    the share of the support set in the adapted class means and priors (see module doc).
    ``seed`` is accepted for the common interface; LDA has no randomness.
    """

    shrinkage: float | Literal["auto"] | None = None
    mean_weight: float = 1.0
    seed: int = 0

    def __post_init__(self) -> None:
        super().__post_init__()
        if not 0.0 <= self.mean_weight <= 1.0:
            raise ValueError(f"mean_weight must lie in [0, 1], got {self.mean_weight}")
        shrinkage_ok = self.shrinkage in (None, "auto") or (
            isinstance(self.shrinkage, int | float) and 0.0 <= self.shrinkage <= 1.0
        )
        if not shrinkage_ok:
            raise ValueError(f"shrinkage must be None, 'auto' or in [0, 1], got {self.shrinkage}")
        self.model_: LinearDiscriminantAnalysis | None = None
        self._pre_x: np.ndarray | None = None
        self._pre_y: np.ndarray | None = None

    def _estimator(self, priors: np.ndarray | None = None) -> LinearDiscriminantAnalysis:
        if self.shrinkage is None:
            return LinearDiscriminantAnalysis(solver="svd", priors=priors)
        return LinearDiscriminantAnalysis(solver="lsqr", shrinkage=self.shrinkage, priors=priors)

    def _fit(self, x: np.ndarray, y: np.ndarray) -> None:
        self._pre_x = self._pre_y = None
        self.model_ = self._estimator().fit(flatten_scaled(x), y)

    def _pretrain(self, x: np.ndarray, y: np.ndarray) -> None:
        self._fit(x, y)
        self._pre_x, self._pre_y = x, y

    def _adapt(self, x: np.ndarray, y: np.ndarray) -> None:
        sources = [(flatten_scaled(self._pre_x), self._pre_y), (flatten_scaled(x), y)]
        (pre_means, pre_priors), (sup_means, sup_priors) = (_class_stats(*s) for s in sources)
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
        # re-centre every window on the target mean of its class (see module doc)
        for (features, labels), means in zip(sources, (pre_means, sup_means), strict=True):
            for k in np.unique(labels):
                features[labels == k] += target_means[k] - means[k]
        features = np.concatenate([f for f, _ in sources])
        labels = np.concatenate([lab for _, lab in sources])
        present = np.unique(labels)  # the estimator's classes_, in order
        self.model_ = self._estimator(priors[present] / priors[present].sum()).fit(features, labels)

    def _predict_proba(self, x: np.ndarray) -> np.ndarray:
        return expand_proba(self.model_.predict_proba(flatten_scaled(x)), self.model_.classes_)


def _class_stats(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-intent means ``(3, D)`` (NaN rows for absent intents) and priors ``(3,)``."""
    means = np.full((N_CLASSES, x.shape[1]), np.nan, dtype=x.dtype)
    counts = np.bincount(y, minlength=N_CLASSES).astype(np.float64)
    for k in np.flatnonzero(counts):
        means[k] = x[y == k].mean(axis=0)
    return means, counts / counts.sum()
