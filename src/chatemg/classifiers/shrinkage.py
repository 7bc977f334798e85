"""Shrinkage LDA solved by Cholesky: scikit-learn's ``lsqr`` LDA, without its 2048-wide SVD.

scikit-learn's ``LinearDiscriminantAnalysis(solver="lsqr", shrinkage=...)`` estimates the
pooled within-class covariance (each class's, Ledoit-Wolf-shrunk on standardised features,
weighted by the priors) and then solves ``covariance @ coef.T = means.T`` with
``scipy.linalg.lstsq``, an SVD-based least-squares solver. On the benchmark's 2048 features that
solve took ~45 s of a ~50 s fit on one contended core of the CI machine, against 0.7 s for the
``svd`` solver - every Self and ChatEMG cell fits one LDA per recording. A shrunk covariance
is symmetric positive definite (shrinkage > 0 adds a multiple of the identity), so the same
system is solved exactly by a Cholesky factorisation (~1/10 of the work). The covariance is
estimated with scikit-learn's public estimators (``StandardScaler``, ``ledoit_wolf``,
``empirical_covariance``, ``shrunk_covariance``) the way its LDA does; the tests check the
probabilities against scikit-learn's ``lsqr`` LDA.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from scipy.linalg import LinAlgError, cho_factor, cho_solve
from scipy.special import softmax
from sklearn.base import BaseEstimator, ClassifierMixin
from sklearn.covariance import empirical_covariance, ledoit_wolf, shrunk_covariance
from sklearn.model_selection import GridSearchCV, StratifiedKFold
from sklearn.preprocessing import StandardScaler

#: The shrinkages a cross-validated LDA chooses from (``classifier=lda_cv``).
SHRINKAGE_GRID = (0.01, 0.05, 0.1, 0.2, 0.3, 0.5, 0.7, 0.9)
#: Its folds: stratified and unshuffled, so each intent's windows fall in contiguous blocks
#: and a window is seldom scored beside the overlapping neighbours it was trained with.
CV_FOLDS = 5


@dataclass
class ShrinkageLDA(ClassifierMixin, BaseEstimator):
    """Linear discriminant analysis with a shrunk pooled covariance (see module doc); a
    scikit-learn estimator, so scikit-learn's own search can choose its shrinkage."""

    shrinkage: float | Literal["auto"] = "auto"
    priors: np.ndarray | None = None

    def fit(self, x: np.ndarray, y: np.ndarray) -> ShrinkageLDA:
        self.classes_, indices = np.unique(y, return_inverse=True)
        counts = np.bincount(indices).astype(np.float64)
        self.priors_ = counts / counts.sum() if self.priors is None else np.asarray(self.priors)
        self.means_ = np.stack([x[indices == k].mean(axis=0) for k in range(len(counts))])
        self.covariance_ = sum(
            prior * self._covariance(x[indices == k]) for k, prior in enumerate(self.priors_)
        )
        try:
            factor = cho_factor(self.covariance_, lower=True)
        except LinAlgError:  # shrinkage 0 on too few windows: singular, as lsqr would be too
            raise ValueError(
                "the pooled covariance is singular (shrinkage 0 with fewer windows than"
                " features); use shrinkage='auto' or a value above 0"
            ) from None
        self.coef_ = cho_solve(factor, self.means_.T).T
        self.intercept_ = -0.5 * np.sum(self.means_ * self.coef_, axis=1) + np.log(self.priors_)
        return self

    def _covariance(self, x: np.ndarray) -> np.ndarray:
        if self.shrinkage == "auto":  # Ledoit-Wolf on standardised features, scaled back
            scaler = StandardScaler().fit(x)
            covariance = ledoit_wolf(scaler.transform(x))[0]
            return scaler.scale_[:, None] * covariance * scaler.scale_[None, :]
        return shrunk_covariance(empirical_covariance(x), self.shrinkage)

    def decision_function(self, x: np.ndarray) -> np.ndarray:
        return x @ self.coef_.T + self.intercept_

    def predict_proba(self, x: np.ndarray) -> np.ndarray:
        return softmax(self.decision_function(x), axis=1)

    def predict(self, x: np.ndarray) -> np.ndarray:
        return self.classes_[np.argmax(self.decision_function(x), axis=1)]


def cross_validated_shrinkage(x: np.ndarray, y: np.ndarray) -> float:
    """The shrinkage of :data:`SHRINKAGE_GRID` with the best cross-validated accuracy on
    ``(x, y)`` (scikit-learn's ``GridSearchCV`` over :data:`CV_FOLDS` stratified, unshuffled
    folds; fewer where an intent has fewer windows): how a lab would tune LDA on its support
    set instead of trusting Ledoit-Wolf."""
    folds = min(CV_FOLDS, int(np.bincount(np.unique(y, return_inverse=True)[1]).min()))
    if folds < 2:
        return float(ledoit_wolf(StandardScaler().fit_transform(x))[1])
    search = GridSearchCV(
        ShrinkageLDA(), {"shrinkage": list(SHRINKAGE_GRID)}, cv=StratifiedKFold(folds)
    )
    return float(search.fit(x, y).best_params_["shrinkage"])
