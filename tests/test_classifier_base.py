"""Intent classifiers: the shared interface, scaling, input checks, accuracy and determinism."""

from __future__ import annotations

import numpy as np
import pytest

from chatemg.classifiers import (
    CLASSES,
    LDAClassifier,
    RandomForestIntentClassifier,
    TransformerClassifier,
    scale_to_unit,
)

from builders import CLASSIFIERS, make_windows

pytestmark = pytest.mark.usefixtures("one_thread")


def test_scale_to_unit_known_values():
    out = scale_to_unit(np.array([0, 999, 333, 666], dtype=np.int16))
    assert out.dtype == np.float32
    np.testing.assert_allclose(out, [-1.0, 1.0, -1 / 3, 1 / 3], atol=1e-6)


@pytest.mark.parametrize("name", CLASSIFIERS)
def test_separable_windows_are_classified(name):
    x, y = make_windows(150, seed=0)
    xq, yq = make_windows(150, seed=1)
    classifier = CLASSIFIERS[name]().fit(x, y)
    predicted = classifier.predict(xq)
    assert predicted.shape == (150,) and predicted.dtype == np.int64
    assert np.mean(predicted == yq) >= 0.9  # chance is 1/3
    proba = classifier.predict_proba(xq)
    assert proba.shape == (150, 3)
    np.testing.assert_allclose(proba.sum(axis=1), 1.0, atol=1e-6)


@pytest.mark.parametrize("name", CLASSIFIERS)
def test_same_seed_same_predictions(name):
    x, y = make_windows(90, seed=0, noise=250)  # overlapping classes: the model's choices show
    xq, _ = make_windows(60, seed=1, noise=250)
    runs = [CLASSIFIERS[name](seed=s).fit(x, y).predict_proba(xq) for s in (0, 0, 1)]
    np.testing.assert_array_equal(runs[0], runs[1])
    if name in ("rf", "transformer"):  # the seed reaches the trees' and the weights' draws
        assert not np.array_equal(runs[0], runs[2])


@pytest.mark.parametrize("name", ["lda", "rf"])
def test_probabilities_cover_every_intent_when_training_lacks_one(name):
    x, y = make_windows(120, seed=0)
    keep = y != 1
    classifier = CLASSIFIERS[name]().fit(x[keep], y[keep])
    proba = classifier.predict_proba(x)
    assert proba.shape == (120, 3) and np.all(proba[:, 1] == 0)
    assert set(classifier.predict(x)) <= {0, 2}
    assert CLASSES.tolist() == [0, 1, 2]


X, Y = make_windows(12, seed=0)
BAD_INPUTS = {
    "2-D windows": (X[:, :, 0], Y, "must be shaped \\(N, L, 8\\)"),
    "7 channels": (X[:, :, :7], Y, "must be shaped \\(N, L, 8\\)"),
    "no windows": (X[:0], Y[:0], "at least one window"),
    "already scaled": (scale_to_unit(X), Y, "must lie in 0..999"),
    "above 999": (X + 1000, Y, "must lie in 0..999"),
    "label 3": (X, np.where(Y == 2, 3, Y), "intent codes \\[0, 1, 2\\].*got \\[3\\]"),
    "label -1": (X, np.where(Y == 0, -1, Y), "intent codes .*got \\[-1\\]"),
    "float labels": (X, Y.astype(float), "must be integer intent codes"),
    "too few labels": (X, Y[:-1], "must be shaped \\(12,\\) to match the windows"),
    "one intent": (X, np.zeros(12, dtype=int), "at least two intents"),
}


@pytest.mark.parametrize("name", CLASSIFIERS)
@pytest.mark.parametrize("case", BAD_INPUTS)
def test_bad_training_input_raises_value_error(name, case):
    x, y, message = BAD_INPUTS[case]
    with pytest.raises(ValueError, match=message):
        CLASSIFIERS[name]().fit(x, y)
    with pytest.raises(ValueError, match=message):
        CLASSIFIERS[name]().pretrain(x, y)


def test_pretraining_groups_must_match_the_windows():
    with pytest.raises(ValueError, match="pre-training groups must be shaped \\(12,\\)"):
        LDAClassifier().pretrain(X, Y, groups=np.zeros(11))


def near_rank_windows(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Weakly separated intents on 16 x 8 = 128 features, noise far above the class shift."""
    rng = np.random.default_rng(seed)
    y = rng.integers(0, 3, n)
    level = np.full((n, 8), 450.0)
    level[y == 1, :4] += 25
    level[y == 2, 4:] += 25
    x = level[:, None, :] + rng.normal(0, 40, (n, 16, 8))
    return np.clip(np.rint(x), 0, 999).astype(np.int16), y


def test_shrinkage_lda_beats_svd_lda_when_windows_are_as_many_as_features():
    # 128 training windows for 128 features: the unregularised covariance is barely invertible
    # and the svd solver's discriminant fits the noise (the peak of its error curve)
    train, (xq, yq) = near_rank_windows(128, seed=1), near_rank_windows(600, seed=2)
    svd = np.mean(LDAClassifier(shrinkage=None).fit(*train).predict(xq) == yq)
    shrunk = np.mean(LDAClassifier(shrinkage="auto").fit(*train).predict(xq) == yq)
    assert svd < 0.7 and shrunk > 0.9, (svd, shrunk)


@pytest.mark.parametrize("name", CLASSIFIERS)
def test_misuse_of_a_fitted_classifier_raises(name):
    x, y = make_windows(60, seed=0)
    with pytest.raises(RuntimeError, match="before fit"):
        CLASSIFIERS[name]().predict(x)
    with pytest.raises(RuntimeError, match="needs pretrain"):
        CLASSIFIERS[name]().adapt(x, y)
    classifier = CLASSIFIERS[name](max_epochs=2) if name == "transformer" else CLASSIFIERS[name]()
    classifier.pretrain(x, y)
    with pytest.raises(ValueError, match="windows have 16 steps, the classifier was trained on 32"):
        classifier.predict(x[:, :16])
    with pytest.raises(ValueError, match="support windows have 16 steps"):
        classifier.adapt(x[:, :16], y)
    with pytest.raises(ValueError, match=r"support labels .*got \[7\]"):
        classifier.adapt(x, np.full(60, 7))
    classifier.fit(x, y)  # from scratch: the pre-training is gone
    with pytest.raises(RuntimeError, match="needs pretrain"):
        classifier.adapt(x, y)


def test_constructor_settings_are_checked():
    with pytest.raises(ValueError, match="mean_weight"):
        LDAClassifier(mean_weight=1.5)
    with pytest.raises(ValueError, match="shrinkage"):
        LDAClassifier(shrinkage=2.0)
    with pytest.raises(ValueError, match="adapt_trees"):
        RandomForestIntentClassifier(adapt_trees=0)
    with pytest.raises(ValueError, match="multiple of n_heads"):
        TransformerClassifier(d_model=30)
    with pytest.raises(ValueError, match="val_fraction"):
        TransformerClassifier(val_fraction=1.0)


@pytest.mark.parametrize("shrinkage", ["auto", 0.3])
def test_cholesky_shrinkage_lda_is_scikit_learns_lsqr_lda(shrinkage):
    from sklearn.discriminant_analysis import LinearDiscriminantAnalysis

    from chatemg.classifiers.shrinkage import ShrinkageLDA

    x, y = near_rank_windows(120, seed=3)
    xq, _ = near_rank_windows(50, seed=4)
    features, query = scale_to_unit(x).reshape(120, -1), scale_to_unit(xq).reshape(50, -1)
    priors = np.array([0.5, 0.3, 0.2])
    ours = ShrinkageLDA(shrinkage, priors).fit(features, y)
    theirs = LinearDiscriminantAnalysis(solver="lsqr", shrinkage=shrinkage, priors=priors)
    theirs.fit(features, y)
    np.testing.assert_allclose(ours.predict_proba(query), theirs.predict_proba(query), atol=1e-5)
    np.testing.assert_allclose(ours.means_, theirs.means_, atol=1e-6)
    np.testing.assert_allclose(ours.covariance_, theirs.covariance_, rtol=1e-6, atol=1e-8)
    with pytest.raises(ValueError, match="pooled covariance is singular"):
        ShrinkageLDA(0.0).fit(features, y)  # 120 windows, 128 features, no shrinkage
