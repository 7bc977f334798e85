"""Between the classifier and the hand: confidence rejection, a majority vote, the orthosis rule.

A classifier answers at every prediction step, sure or not, and a hand that follows every
answer flickers. Two options a bundle carries (``bundle.json``'s ``controller``) make it
steadier, each at a cost in latency that the patient metrics measure
(:mod:`chatemg.session.patient_metrics`), as LibEMG's online classifier applies them:

- ``reject_below``: a prediction whose confidence (the classifier's largest probability) is
  below it is *rejected*: the controller decides :data:`REJECTED` and the orthosis holds its
  state. A hesitant classifier then leaves the hand where it is instead of moving it wrongly.
- ``vote``: the decision is the most frequent of the last ``vote`` outputs after rejection (a
  rejection is one of them), a tie going to the most recent of the tied. A flicker shorter than
  half the vote never reaches the hand; a new intent waits for about half the vote to agree.

Rejection comes first and the vote second (LibEMG's order). The orthosis rule then turns
decisions into the hand's state: open opens, close closes, anything else (relax, a rejection)
holds the previous state.
"""

from __future__ import annotations

from collections import Counter, deque
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from chatemg.classifiers import CLASSES
from chatemg.intents import Intent

#: The decision of a rejected prediction (LibEMG's code for one).
REJECTED = -1
#: The intents that move the hand; every other decision holds it.
MOVING = (int(Intent.OPEN), int(Intent.CLOSE))


def orthosis_state(previous: int, decision: int) -> int:
    """Open -> open, close -> close, anything else (relax, rejected) -> the previous state."""
    return decision if decision in MOVING else previous


@dataclass(frozen=True)
class Controller:
    """The controller options of a bundle (module doc); the defaults pass every intent on."""

    reject_below: float | None = None
    vote: int = 1

    def __post_init__(self) -> None:
        if self.reject_below is not None and not 0 < self.reject_below <= 1:
            raise ValueError(f"reject_below must lie in (0, 1], got {self.reject_below}")
        if self.vote < 1:
            raise ValueError(f"vote must be >= 1 predictions, got {self.vote}")

    @property
    def rejects(self) -> bool:
        return self.reject_below is not None

    def params(self) -> dict[str, Any]:
        return asdict(self)

    @staticmethod
    def from_params(params: Mapping[str, Any] | None) -> Controller:
        """The options ``params`` records (a bundle written before them: the defaults)."""
        params = params or {}
        reject_below = params.get("reject_below")
        return Controller(
            reject_below=None if reject_below is None else float(reject_below),
            vote=int(params.get("vote", 1)),
        )

    def start(self) -> Decider:
        """A fresh state for one stream."""
        return Decider(self)

    def decide(self, probabilities: np.ndarray) -> np.ndarray:
        """The decisions ``(N,)`` of one stream's predictions in order, from their class
        probabilities ``(N, 3)``: those a :class:`Decider` makes one by one
        (``tests/test_controller.py`` checks they are equal), computed over the whole stream at
        once, because a benchmark decides millions of predictions."""
        probabilities = np.asarray(probabilities)
        best = np.argmax(probabilities, axis=1)
        outputs = CLASSES[best].astype(np.int64)
        if self.rejects:
            confidence = np.take_along_axis(probabilities, best[:, None], axis=1)[:, 0]
            outputs[confidence < self.reject_below] = REJECTED
        if self.vote == 1 or len(outputs) == 0:
            return outputs
        codes = np.array([REJECTED, *CLASSES], dtype=np.int64)
        seen = outputs[:, None] == codes  # (N, 4): which output each prediction is
        total = np.cumsum(seen, axis=0)
        earlier = np.vstack([np.zeros((self.vote, len(codes)), np.int64), total[: -self.vote]])
        counts = total - earlier[: len(total)]  # of each output among the last `vote`
        steps = np.arange(len(outputs))[:, None]
        latest = np.maximum.accumulate(np.where(seen, steps, -1), axis=0)
        tied = counts == counts.max(axis=1, keepdims=True)
        return codes[np.argmax(np.where(tied, latest, -2), axis=1)]


#: The controller that passes every prediction on: a bundle's, and a benchmark cell's, default.
DIRECT = Controller()


class Decider:
    """A controller's state over one stream: :meth:`push` a prediction, get its decision."""

    def __init__(self, controller: Controller) -> None:
        self.controller = controller
        self._outputs: deque[int] = deque(maxlen=controller.vote)

    def push(self, probabilities: np.ndarray) -> tuple[int, float, int]:
        """The classifier's intent, its confidence and the decision of one prediction, from its
        class probabilities ``(3,)`` (relax, open, close; the first of a tie wins, as in
        :meth:`~chatemg.classifiers.IntentClassifier.predict`)."""
        best = int(np.argmax(probabilities))
        intent, confidence = int(CLASSES[best]), float(probabilities[best])
        threshold = self.controller.reject_below
        rejected = threshold is not None and confidence < threshold
        self._outputs.append(REJECTED if rejected else intent)
        counts = Counter(self._outputs)
        most = max(counts.values())
        return intent, confidence, next(o for o in reversed(self._outputs) if counts[o] == most)
