"""What a patient feels from the orthosis rule's output: onset latency and false activations.

Pure functions of the labels per step, the steps where a prediction was made, the orthosis
state after each prediction (:func:`chatemg.session.stream.orthosis_state`: open opens, close
closes, relax holds) and the sample rate. docs/sessions.md ("What a patient feels") states the
definitions; in short:

- The output state holds between predictions, and is defined from the first predicted step on;
  the labels before it are not looked at.
- The labels are cut into *runs* of one label. A run of ``open`` or ``close`` that begins after
  the first step (a label change to it, from any other label) is an *onset*. A change to
  ``relax`` is none: relax moves nothing, so nothing can be late.
- An onset's latency is the time from its first step to the first step of the run at which the
  state equals the run's intent (0 when it already does); a run the state never reaches is a
  *missed onset*, counted apart and left out of the median.
- Every run of a valid intent has an *expected state*: its own intent for ``open`` and
  ``close``; for ``relax`` the intent of the last ``open`` or ``close`` run before it (the hand
  should stay where the patient put it), ``relax`` (the unmoved starting state) when none.
- A run's *steady time* is the whole run for ``relax`` and for the first run, and for an onset
  the steps from the one its intent is reached on (none for a missed onset). A *false
  activation* is a state switch (a prediction whose state differs from the state before it) at
  a step inside steady time, to a state other than the run's expected state;
  ``false_activations_per_min`` divides their count by the steady time in minutes.
- Samples labelled ``none`` end a run and are no steady time.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from chatemg.intents import Intent
from chatemg.recording import SAMPLE_RATE_HZ

#: The intents whose runs are onsets (a change to relax moves nothing).
MOVING = (int(Intent.OPEN), int(Intent.CLOSE))


@dataclass(frozen=True)
class PatientMetrics:
    """Onset latencies (ms) of the reached onsets, missed onsets, false activations and the
    steady time (steps) they were counted over; several streams pool with :meth:`pool`."""

    latencies_ms: tuple[float, ...] = ()
    missed_onsets: int = 0
    false_activations: int = 0
    steady_steps: int = 0
    sample_rate: float = SAMPLE_RATE_HZ

    @property
    def onset_latency_ms(self) -> float:
        """Median latency over the reached onsets (NaN with none)."""
        return float(np.median(self.latencies_ms)) if self.latencies_ms else float("nan")

    @property
    def false_activations_per_min(self) -> float:
        """False activations per minute of steady time (NaN with no steady time)."""
        if self.steady_steps == 0:
            return float("nan")
        return self.false_activations / (self.steady_steps / self.sample_rate / 60.0)

    def summary(self) -> dict[str, float | int]:
        """The three numbers the CLI prints and the benchmark's per-recording table holds."""
        return {
            "onset_latency_ms": self.onset_latency_ms,
            "missed_onsets": self.missed_onsets,
            "false_activations_per_min": self.false_activations_per_min,
        }

    @staticmethod
    def pool(parts: Iterable[PatientMetrics]) -> PatientMetrics:
        """One set of metrics over several streams (all at one sample rate)."""
        parts = list(parts)
        rates = {p.sample_rate for p in parts}
        if len(rates) > 1:
            raise ValueError(f"cannot pool streams of different sample rates {sorted(rates)}")
        return PatientMetrics(
            latencies_ms=tuple(v for p in parts for v in p.latencies_ms),
            missed_onsets=sum(p.missed_onsets for p in parts),
            false_activations=sum(p.false_activations for p in parts),
            steady_steps=sum(p.steady_steps for p in parts),
            sample_rate=rates.pop() if rates else SAMPLE_RATE_HZ,
        )


#: The summary of a stream the metrics do not apply to (no labels, or not one continuous capture).
NAN_SUMMARY = {
    "onset_latency_ms": float("nan"),
    "missed_onsets": float("nan"),
    "false_activations_per_min": float("nan"),
}


def orthosis_states(intents: np.ndarray, start: int = int(Intent.RELAX)) -> np.ndarray:
    """The orthosis state after each of ``intents`` in turn (relax holds, from ``start``)."""
    states = np.empty(len(intents), dtype=np.int64)
    state = start
    for i, intent in enumerate(np.asarray(intents, dtype=np.int64)):
        state = state if intent == int(Intent.RELAX) else int(intent)
        states[i] = state
    return states


def patient_metrics(
    labels: np.ndarray,
    steps: np.ndarray,
    states: np.ndarray,
    sample_rate: float = SAMPLE_RATE_HZ,
    start_state: int = int(Intent.RELAX),
) -> PatientMetrics:
    """The metrics of one stream (module doc): ``labels`` per step ``(T,)``, the predicted
    ``steps`` (increasing) and the orthosis ``states`` after each; ``start_state`` is the state
    before the first prediction (the one its switch is measured from)."""
    labels = np.asarray(labels, dtype=np.int64)
    steps = np.asarray(steps, dtype=np.int64)
    states = np.asarray(states, dtype=np.int64)
    if steps.shape != states.shape or steps.ndim != 1:
        raise ValueError(f"steps {steps.shape} and states {states.shape} must be one (N,) each")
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
    return PatientMetrics(tuple(latencies), missed, false, steady, sample_rate)
