"""Random forest on the flattened window (the paper's RF baseline).

The window is rescaled to ``[-1, 1]``, flattened to one ``L * 8`` vector and classified by
scikit-learn's ``RandomForestClassifier`` (``n_estimators=100``, otherwise its defaults; the
paper used scikit-learn). ``n_jobs`` only changes speed, never the trees.

*Fine-tune* for a forest (there is no gradient to follow): **a forest grown on the pre-training
windows, extended with ``adapt_trees`` trees grown on the support windows**, the way
``warm_start`` adds trees, and one soft vote over all of them. Trees cannot be re-fitted, but a
forest is an average, so the support set can add its own votes: the pre-training trees bring
what holds across recordings, the support trees what is particular to this one, and
``adapt_trees / (n_estimators + adapt_trees)`` sets how much the new recording weighs (default
100 + 100: half). The vote is computed here rather than by scikit-learn's ``warm_start`` because
a support set may lack an intent that pre-training had, and scikit-learn's forest cannot hold
trees over different class sets; the result is the same average of per-tree probabilities a
single forest would compute. The support trees get their own random stream derived from
``seed``. ``adapt`` replaces the support trees of any earlier ``adapt``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from sklearn.ensemble import RandomForestClassifier

from chatemg.classifiers.base import IntentClassifier, expand_proba, flatten_scaled


@dataclass
class RandomForestIntentClassifier(IntentClassifier):
    """scikit-learn random forest on the flattened scaled window; *Fine-tune* adds trees."""

    n_estimators: int = 100
    adapt_trees: int = 100
    n_jobs: int = 1
    seed: int = 0

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.n_estimators < 1 or self.adapt_trees < 1:
            raise ValueError(
                f"n_estimators and adapt_trees must be >= 1, got {self.n_estimators},"
                f" {self.adapt_trees}"
            )
        self.forests_: list[RandomForestClassifier] = []

    @property
    def estimators_(self) -> list:
        """Every tree that votes: the pre-training (or *Self*) trees, then the support trees."""
        return [tree for forest in self.forests_ for tree in forest.estimators_]

    def _forest(self, n_trees: int, random_state: int, x: np.ndarray, y: np.ndarray):
        forest = RandomForestClassifier(
            n_estimators=n_trees, n_jobs=self.n_jobs, random_state=random_state
        )
        return forest.fit(flatten_scaled(x), y)

    def _fit(self, x: np.ndarray, y: np.ndarray) -> None:
        self.forests_ = [self._forest(self.n_estimators, self.seed, x, y)]

    def _pretrain(self, x: np.ndarray, y: np.ndarray, groups: np.ndarray) -> None:
        self._fit(x, y)  # one model over all recordings: groups play no part

    def _adapt(self, x: np.ndarray, y: np.ndarray) -> None:
        # a random stream of their own, so the support trees do not replay the first trees' draws
        stream = int(np.random.default_rng([self.seed, 1]).integers(2**31 - 1))
        self.forests_ = [self.forests_[0], self._forest(self.adapt_trees, stream, x, y)]

    def _predict_proba(self, x: np.ndarray) -> np.ndarray:
        features = flatten_scaled(x)
        total = sum(
            len(f.estimators_) * expand_proba(f.predict_proba(features), f.classes_)
            for f in self.forests_
        )
        return total / len(self.estimators_)
