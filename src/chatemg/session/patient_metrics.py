"""What a patient feels from a stream: when the hand moves, when it moves wrongly, how it flickers.

Pure functions of the labels per step, the steps where a prediction was made, the orthosis
state after each (:func:`chatemg.session.controller.orthosis_state`: open opens, close closes,
anything else holds) and, for the errors of the decisions themselves, the controller's decision
at each (:mod:`chatemg.session.controller`: the classifier's intent after rejection and vote).
docs/sessions.md ("What a patient feels") states the definitions; in short:

- The output state holds between predictions, and is defined from the first predicted step on;
  the labels before it are not looked at.
- The labels are cut into *runs* of one label. A run of ``open`` or ``close`` that begins after
  the first step (a label change to it, from any other label) is an *onset*. A change to
  ``relax`` is none: relax moves nothing, so nothing can be late.
- An onset's latency is the time from its first step to the first step of the run at which the
  state equals the run's intent (0 when it already does); a run the state never reaches is a
  *missed onset*, counted apart and left out of the median. ``completion_rate``: the share of
  the ``onsets`` reached.
- Every run of a valid intent has an *expected state*: its own intent for ``open`` and
  ``close``; for ``relax`` the intent of the last ``open`` or ``close`` run before it (the hand
  should stay where the patient put it), ``relax`` (the unmoved starting state) when none.
- A run's *steady time* is the whole run for ``relax`` and for the first run, and for an onset
  the steps from the one its intent is reached on (none for a missed onset). A *false
  activation* is a state switch (a prediction whose state differs from the state before it) at
  a step inside steady time, to a state other than the run's expected state;
  ``false_activations_per_min`` divides their count by the steady time in minutes.
- Samples labelled ``none`` end a run and are no steady time.

From the decisions, as LibEMG's offline metrics define them (a prediction is *scored* where its
step's label is an intent; LibEMG leaves rejected predictions out of all but the rejection
rate):

- ``active_error``: of the scored decisions of ``open`` or ``close``, the share that differ
  from the label (the hand moved, or moved the wrong way, when the patient did not ask for it).
- ``instability``: the decision changes between consecutive scored predictions in excess of the
  label changes between them, per scored prediction (0 when not in excess).
- ``rejection_rate``: the share of all predictions rejected; NaN when the controller rejects
  nothing by design (no ``reject_below``).
- ``transition_accuracy`` (ReactEMG's): per label change from one intent to another, read on
  the decision held at every step (a rejection holds the one before, relax before the first): a
  buffer of :data:`TRANSITION_BUFFER_S` centred on the change (clipped at the neighbouring
  label changes) must hold only the two intents and switch from the old to the new one, and the
  rest of the new run must hold only the new one; the share of changes that do.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, fields

import numpy as np

from chatemg.intents import Intent
from chatemg.recording import SAMPLE_RATE_HZ
from chatemg.session.controller import MOVING, REJECTED, orthosis_state

#: ReactEMG's buffer around a label change: 200 samples at its 200 Hz, half before and half
#: after the change, in which the switch must happen.
TRANSITION_BUFFER_S = 1.0


def _share(part: int, whole: int) -> float:
    return part / whole if whole else float("nan")


@dataclass(frozen=True)
class PatientMetrics:
    """Onset latencies (ms) of the reached onsets, missed onsets, false activations and the
    steady time (steps) they were counted over, and the counts behind the decisions' errors
    (``rejected`` is None when the controller does not reject); several streams pool with
    :meth:`pool`."""

    latencies_ms: tuple[float, ...] = ()
    missed_onsets: int = 0
    false_activations: int = 0
    steady_steps: int = 0
    sample_rate: float = SAMPLE_RATE_HZ
    active_decisions: int = 0  # scored decisions of open or close
    active_wrong: int = 0  # ... that differ from their label
    scored_decisions: int = 0  # scored, not rejected
    decision_changes: int = 0  # between consecutive scored decisions
    label_changes: int = 0  # between their labels
    transitions: int = 0
    transitions_correct: int = 0
    predictions: int = 0
    rejected: int | None = None

    @property
    def onset_latency_ms(self) -> float:
        """Median latency over the reached onsets (NaN with none)."""
        return float(np.median(self.latencies_ms)) if self.latencies_ms else float("nan")

    @property
    def onsets(self) -> int:
        return len(self.latencies_ms) + self.missed_onsets

    @property
    def false_activations_per_min(self) -> float:
        """False activations per minute of steady time (NaN with no steady time)."""
        if self.steady_steps == 0:
            return float("nan")
        return self.false_activations / (self.steady_steps / self.sample_rate / 60.0)

    def summary(self) -> dict[str, float | int]:
        """The numbers the CLI prints and the benchmark's per-recording table holds."""
        excess = max(self.decision_changes - self.label_changes, 0)
        return {
            "onset_latency_ms": self.onset_latency_ms,
            "missed_onsets": self.missed_onsets,
            "false_activations_per_min": self.false_activations_per_min,
            "onsets": self.onsets,
            "completion_rate": _share(len(self.latencies_ms), self.onsets),
            "active_error": _share(self.active_wrong, self.active_decisions),
            "instability": _share(excess, self.scored_decisions),
            "transition_accuracy": _share(self.transitions_correct, self.transitions),
            "rejection_rate": float("nan")
            if self.rejected is None
            else _share(self.rejected, self.predictions),
        }

    @staticmethod
    def pool(parts: Iterable[PatientMetrics]) -> PatientMetrics:
        """One set of metrics over several streams (all at one sample rate): the counts
        summed, so each rate is over every stream's predictions."""
        parts = list(parts)
        rates = {p.sample_rate for p in parts}
        if len(rates) > 1:
            raise ValueError(f"cannot pool streams of different sample rates {sorted(rates)}")
        rejected = [p.rejected for p in parts if p.rejected is not None]
        summed = ("latencies_ms", "sample_rate", "rejected")
        return PatientMetrics(
            latencies_ms=tuple(v for p in parts for v in p.latencies_ms),
            sample_rate=rates.pop() if rates else SAMPLE_RATE_HZ,
            rejected=sum(rejected) if rejected else None,
            **{
                f.name: sum(getattr(p, f.name) for p in parts)
                for f in fields(PatientMetrics)
                if f.name not in summed
            },
        )


#: The summary of a stream the metrics do not apply to (no labels, or not one continuous capture).
NAN_SUMMARY = dict.fromkeys(PatientMetrics().summary(), float("nan"))


def orthosis_states(decisions: np.ndarray, start: int = int(Intent.RELAX)) -> np.ndarray:
    """The orthosis state after each of ``decisions`` in turn (only open and close move it)."""
    states = np.empty(len(decisions), dtype=np.int64)
    state = start
    for i, decision in enumerate(np.asarray(decisions, dtype=np.int64)):
        state = orthosis_state(state, int(decision))
        states[i] = state
    return states


def patient_metrics(
    labels: np.ndarray,
    steps: np.ndarray,
    states: np.ndarray,
    sample_rate: float = SAMPLE_RATE_HZ,
    start_state: int = int(Intent.RELAX),
    decisions: np.ndarray | None = None,
    rejecting: bool = False,
) -> PatientMetrics:
    """The metrics of one stream (module doc): ``labels`` per step ``(T,)``, the predicted
    ``steps`` (increasing) and the orthosis ``states`` after each; ``start_state`` is the state
    before the first prediction (the one its switch is measured from). ``decisions`` (the
    controller's at each step, :data:`~chatemg.session.controller.REJECTED` for a rejection)
    give the decisions' errors, which stay NaN without them; ``rejecting``: the controller
    rejects, so the rejection rate is measured."""
    labels = np.asarray(labels, dtype=np.int64)
    steps = np.asarray(steps, dtype=np.int64)
    states = np.asarray(states, dtype=np.int64)
    if steps.shape != states.shape or steps.ndim != 1:
        raise ValueError(f"steps {steps.shape} and states {states.shape} must be one (N,) each")
    if decisions is not None and np.shape(decisions) != steps.shape:
        raise ValueError(f"decisions {np.shape(decisions)} must match steps {steps.shape}")
    if steps.size and (np.any(np.diff(steps) <= 0) or steps[0] < 0 or steps[-1] >= len(labels)):
        raise ValueError("predicted steps must increase and lie inside the labels")
    if sample_rate <= 0:
        raise ValueError(f"sample_rate must be > 0, got {sample_rate}")
    if steps.size == 0:
        return PatientMetrics(sample_rate=sample_rate)
    first = int(steps[0])
    seen = labels[first:]
    # the state at every step from the first prediction on, held between predictions
    held = states[np.searchsorted(steps, np.arange(first, len(labels)), side="right") - 1]
    switched = np.zeros(len(seen), dtype=bool)
    before = np.concatenate([[start_state], states[:-1]])
    switched[steps[states != before] - first] = True
    latencies, missed, false, steady = [], 0, 0, 0
    placed = int(start_state)  # the intent of the last open/close run: where the hand should be
    cuts = np.flatnonzero(np.diff(seen)) + 1
    for a, b in zip(np.concatenate([[0], cuts]), np.concatenate([cuts, [len(seen)]]), strict=True):
        label = int(seen[a])
        if label == int(Intent.NONE):
            continue
        settle = int(a)
        if label in MOVING:
            placed = label
            if a > 0:  # a label change to open or close: an onset
                reached = np.flatnonzero(held[a:b] == label)
                if reached.size == 0:
                    missed += 1
                    continue
                settle = int(a + reached[0])
                latencies.append((settle - a) / sample_rate * 1000.0)
        expected = placed
        steady += int(b - settle)
        window = slice(settle, int(b))
        false += int(np.sum(switched[window] & (held[window] != expected)))
    found = (tuple(latencies), missed, false, steady, sample_rate)
    if decisions is None:
        return PatientMetrics(*found)
    decisions = np.asarray(decisions, dtype=np.int64)
    half = round(TRANSITION_BUFFER_S * sample_rate / 2)
    transitions, correct = _transitions(seen, _held(steps, decisions, first, len(labels)), half)
    return PatientMetrics(
        *found, transitions=transitions, transitions_correct=correct,
        **_decision_counts(labels, steps, decisions, rejecting),
    )  # fmt: skip


def _decision_counts(
    labels: np.ndarray, steps: np.ndarray, decisions: np.ndarray, rejecting: bool
) -> dict[str, int | None]:
    """The counts behind active error, instability and the rejection rate (module doc)."""
    truth = labels[steps]
    accepted = decisions != REJECTED
    kept = (truth != int(Intent.NONE)) & accepted
    active = kept & np.isin(decisions, MOVING)
    d, y = decisions[kept], truth[kept]
    return {
        "active_decisions": int(active.sum()),
        "active_wrong": int((decisions[active] != truth[active]).sum()),
        "scored_decisions": int(kept.sum()),
        "decision_changes": int(np.sum(d[1:] != d[:-1])),
        "label_changes": int(np.sum(y[1:] != y[:-1])),
        "predictions": len(decisions),
        "rejected": int((~accepted).sum()) if rejecting else None,
    }


def _held(steps: np.ndarray, decisions: np.ndarray, first: int, length: int) -> np.ndarray:
    """The decision held at every step from ``first`` to ``length``: the last one not rejected
    (relax before any)."""
    accepted = decisions != REJECTED
    kept = np.concatenate([[int(Intent.RELAX)], decisions[accepted]])
    return kept[np.searchsorted(steps[accepted], np.arange(first, length), side="right")]


def _transitions(seen: np.ndarray, held: np.ndarray, half: int) -> tuple[int, int]:
    """(label changes between two intents, those the held decisions followed) (module doc)."""
    changes = np.flatnonzero(np.diff(seen)) + 1
    bounds = np.concatenate([[0], changes, [len(seen)]])  # change i is bounds[i + 1]
    total = correct = 0
    for i, change in enumerate(changes):
        old, new = int(seen[change - 1]), int(seen[change])
        if int(Intent.NONE) in (old, new):
            continue
        total += 1
        start, stop = max(change - half, bounds[i]), bounds[i + 2]
        end = min(change + half, stop)
        buffer = held[start:end]
        switches = np.any((buffer[:-1] == old) & (buffer[1:] == new))
        only_pair = np.isin(buffer, (old, new)).all()
        correct += bool(switches and only_pair and np.all(held[end:stop] == new))
    return total, correct
