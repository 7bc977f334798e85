"""Fine-tune: ``pretrain`` then ``adapt`` uses both the pre-training and the support windows.

The support and query windows come from an armband rotated by half a turn (electrodes shifted by
four), so open and close swap their channels: a pre-trained model alone fails on them, an
adapted one must recover.
"""

from __future__ import annotations

import numpy as np
import pytest

from chatemg.classifiers import LDAClassifier, RandomForestIntentClassifier

from builders import CLASSIFIERS, make_windows, tiny_transformer

pytestmark = pytest.mark.usefixtures("one_thread")


def accuracy(classifier, x, y) -> float:
    return float(np.mean(classifier.predict(x) == y))


@pytest.fixture(scope="module")
def domains():
    return {
        "pretrain": make_windows(300, seed=2),
        "support": make_windows(90, seed=3, shift=4),
        "query": make_windows(300, seed=4, shift=4),
    }


@pytest.mark.parametrize("name", CLASSIFIERS)
def test_adapt_recovers_the_shifted_recording(name, domains):
    # a forest's support trees out-vote confidently wrong pre-training trees only when they are
    # more (see the forest test below)
    settings = {"adapt_trees": 60} if name == "rf" else {}
    classifier = CLASSIFIERS[name](**settings).pretrain(*domains["pretrain"])
    before = accuracy(classifier, *domains["query"])
    after = accuracy(classifier.adapt(*domains["support"]), *domains["query"])
    assert before < 0.8 and after >= 0.95, (before, after)


@pytest.mark.parametrize("name", CLASSIFIERS)
def test_adapt_starts_from_the_pretrained_state_every_time(name, domains):
    # a transformer trained 2 epochs each way: any adapt from another state predicts otherwise
    settings = {"max_epochs": 2, "adapt_max_epochs": 2} if name == "transformer" else {}
    classifier = CLASSIFIERS[name](**settings).pretrain(*domains["pretrain"])
    once = classifier.adapt(*domains["support"]).predict_proba(domains["query"][0])
    classifier.adapt(*make_windows(60, seed=9))  # another recording's support set
    again = classifier.adapt(*domains["support"]).predict_proba(domains["query"][0])
    np.testing.assert_array_equal(once, again)


def correlated_windows(per_class: int = 0, n: int = 0, seed: int = 0, shift: int = 0):
    """Small class differences under a large common-mode offset per window.

    Telling the classes apart needs the within-class covariance (which cancels the common
    mode): hard to estimate from 12 support windows, easy from 300 pre-training windows.
    """
    rng = np.random.default_rng(seed)
    y = np.repeat(np.arange(3), per_class) if per_class else rng.integers(0, 3, n)
    level = np.full((len(y), 8), 400.0)
    level[y == 1, :4] += 40
    level[y == 2, 4:] += 40
    level = np.roll(level, shift, axis=1)
    common = rng.normal(0, 150, (len(y), 1, 1))
    x = level[:, None, :] + common + rng.normal(0, 10, (len(y), 16, 8))
    return np.clip(np.rint(x), 0, 999).astype(np.int16), y


def test_mean_adaptive_lda_takes_covariance_from_both_and_means_from_support():
    pretrain = correlated_windows(n=300, seed=1)
    support = correlated_windows(per_class=4, seed=2, shift=2)
    query = correlated_windows(n=300, seed=3, shift=2)
    pretrained_only = accuracy(LDAClassifier().pretrain(*pretrain), *query)
    self_only = accuracy(LDAClassifier().fit(*support), *query)
    adapted = accuracy(LDAClassifier().pretrain(*pretrain).adapt(*support), *query)
    means_kept = accuracy(
        LDAClassifier(mean_weight=0.0).pretrain(*pretrain).adapt(*support), *query
    )
    assert pretrained_only < 0.5 and means_kept < 0.5  # the pre-training means are wrong here
    assert self_only < 0.9 <= adapted  # the pre-training covariance is what support lacks


def shifted_recording(n: int = 0, seed: int = 0, offset: float = 0.0, per_class: int = 0):
    """Open = channels 0-3 up, close = 4-7 up; ``offset`` moves a whole recording along that
    same direction (0-3 up, 4-7 down), as a subject's or a session's level differs."""
    rng = np.random.default_rng(seed)
    y = np.repeat(np.arange(3), per_class) if per_class else rng.integers(0, 3, n)
    level = np.full((len(y), 8), 450.0)
    level[y == 1, :4] += 30
    level[y == 2, 4:] += 30
    level[:, :4] += offset
    level[:, 4:] -= offset
    x = level[:, None, :] + rng.normal(0, 20, (len(y), 16, 8))
    return np.clip(np.rint(x), 0, 999).astype(np.int16), y


@pytest.mark.parametrize("shrinkage", [None, "auto"])
def test_finetune_lda_centres_each_pretraining_recording_on_its_own_class_means(shrinkage):
    # four pre-training recordings far apart along the open-close direction: pooled centring
    # sees that spread as within-class variance and drowns the class shift in it
    parts = [
        shifted_recording(200, seed, offset) for seed, offset in enumerate((-150, 150, -100, 100))
    ]
    x = np.concatenate([p[0] for p in parts])
    y = np.concatenate([p[1] for p in parts])
    groups = np.repeat([f"rec{i}" for i in range(4)], 200)
    support = shifted_recording(seed=5, offset=40, per_class=4)
    query = shifted_recording(600, seed=6, offset=40)
    per_recording = LDAClassifier(shrinkage=shrinkage).pretrain(x, y, groups).adapt(*support)
    pooled = LDAClassifier(shrinkage=shrinkage).pretrain(x, y).adapt(*support)
    assert accuracy(per_recording, *query) >= 0.95 and accuracy(pooled, *query) < 0.8


def test_adapted_lda_means_are_the_support_means(domains):
    from chatemg.classifiers.base import flatten_scaled

    x, y = domains["support"]
    lda = LDAClassifier().pretrain(*domains["pretrain"]).adapt(x, y)
    expected = np.stack([flatten_scaled(x[y == k]).mean(axis=0) for k in range(3)])
    np.testing.assert_allclose(lda.model_.means_, expected, atol=1e-5)
    np.testing.assert_allclose(lda.model_.priors_, np.bincount(y) / len(y), atol=1e-6)


def test_forest_grows_support_trees_beside_the_pretrained_ones(domains):
    forest = RandomForestIntentClassifier(n_estimators=20, adapt_trees=25)
    forest.pretrain(*domains["pretrain"])
    pretrained_trees = list(forest.estimators_)
    assert len(pretrained_trees) == 20
    forest.adapt(*domains["support"])
    assert len(forest.estimators_) == 45
    assert forest.estimators_[:20] == pretrained_trees  # the pre-training trees still vote
    forest.adapt(*domains["support"])
    assert len(forest.estimators_) == 45  # a second adapt replaces the support trees
    # both sources vote: on the swapped open and close windows the 20 pre-training trees say
    # the wrong intent, the 25 support trees the right one, so the majority is right but the
    # right intent's probability is about 25 / 45, not the support trees' own ~1
    x, y = domains["query"]
    moved = y != 0
    right = forest.predict_proba(x[moved])[np.arange(moved.sum()), y[moved]]
    assert accuracy(forest, x, y) >= 0.95
    assert right.mean() == pytest.approx(25 / 45, abs=0.1)
    support_only = RandomForestIntentClassifier(n_estimators=25).fit(*domains["support"])
    assert support_only.predict_proba(x[moved])[np.arange(moved.sum()), y[moved]].mean() > 0.9


def test_transformer_fine_tunes_the_pretrained_weights(domains):
    classifier = tiny_transformer(adapt_lr=0.0, adapt_max_epochs=2)
    classifier.pretrain(*domains["pretrain"])
    pretrained = classifier.predict_proba(domains["query"][0])
    classifier.adapt(*domains["support"])  # lr 0: the weights stay the pre-trained ones
    np.testing.assert_allclose(classifier.predict_proba(domains["query"][0]), pretrained, atol=1e-6)
    assert classifier.result_.n_train + classifier.result_.n_val == len(domains["support"][1])
