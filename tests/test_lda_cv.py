"""LDA tuned as a lab would: its shrinkage chosen by cross-validation on the support set."""

import numpy as np
import pytest

from chatemg.classifiers.linear import LDAClassifier
from chatemg.classifiers.shrinkage import SHRINKAGE_GRID, ShrinkageLDA, cross_validated_shrinkage


def windows(n: int, seed: int, length: int = 16) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    y = np.repeat(np.arange(3), n)
    x = rng.normal(100, 30, size=(3 * n, length, 8)) + 40 * y[:, None, None]
    return np.clip(x, 0, 999).astype(np.int16), y


def test_the_search_picks_a_grid_value_and_the_classifier_keeps_it():
    x, y = windows(20, 0)
    clf = LDAClassifier(shrinkage="cv").fit(x, y)
    assert clf.shrinkage_ in SHRINKAGE_GRID
    features = clf._features(x)
    assert clf.shrinkage_ == cross_validated_shrinkage(features, y)  # deterministic
    assert clf.model_.shrinkage == clf.shrinkage_
    test_x, test_y = windows(10, 1)
    assert np.mean(clf.predict(test_x) == test_y) > 0.8


def test_the_choice_is_the_best_mean_accuracy_over_the_folds():
    """The search's choice recomputed by hand: each grid value's mean accuracy over the five
    stratified, unshuffled folds, the first best."""
    from sklearn.model_selection import StratifiedKFold

    x, y = windows(15, 4, length=32)
    features = x.reshape(len(x), -1).astype(float) / 999
    folds = list(StratifiedKFold(5).split(features, y))
    scores = [
        np.mean([ShrinkageLDA(a).fit(features[t], y[t]).score(features[v], y[v]) for t, v in folds])
        for a in SHRINKAGE_GRID
    ]
    assert cross_validated_shrinkage(features, y) == SHRINKAGE_GRID[int(np.argmax(scores))]


def test_a_shrinkage_lda_is_a_scikit_learn_classifier():
    x, y = windows(10, 3)
    flat = x.reshape(len(x), -1).astype(float)
    model = ShrinkageLDA(0.5).fit(flat, y)
    assert model.get_params() == {"shrinkage": 0.5, "priors": None}
    assert model.score(flat, y) == pytest.approx(np.mean(model.predict(flat) == y))
