"""Replaying a recording through a bundle as a device would: one 100 Hz step at a time.

The classifier sees the last ``window_length`` samples whenever a prediction is due (every
``every`` steps); the bundle's controller (:mod:`chatemg.session.controller`) turns its intent
and confidence into a decision (rejected below the confidence threshold, voted over the last
predictions) and the decision drives the orthosis by the paper's rule: *open* opens, *close*
closes, anything else holds the previous state. Each prediction (classifier and controller) is
timed on its own, as on a device, so the latency is the one a patient would feel (plus the
window's own length). Each row carries the classifier's probabilities (``p_relax``, ``p_open``,
``p_close``); the intent is their argmax.
"""

from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass

import numpy as np
import pandas as pd

from chatemg.classifiers import CLASSES
from chatemg.data.causal import CausalStream
from chatemg.intents import Intent
from chatemg.recording import N_CHANNELS, SAMPLE_RATE_HZ
from chatemg.session.bundle import Bundle, BundleError
from chatemg.session.controller import orthosis_state


@dataclass(frozen=True)
class StreamResult:
    """Per-prediction rows (:data:`COLUMNS`: step, time, the classifier's intent and its
    confidence, the controller's decision, the orthosis state, label, latency) and their
    summary."""

    predictions: pd.DataFrame

    @property
    def accuracy(self) -> float | None:
        """Intent accuracy against the labels at the predicted steps (None without labels)."""
        labelled = self.predictions[self.predictions["label"] != int(Intent.NONE)]
        if labelled.empty:
            return None
        return float((labelled["intent"] == labelled["label"]).mean())

    def latency_ms(self) -> dict[str, float]:
        """The classifier call's time per prediction: median, p95, max."""
        return _spread(self.predictions["latency_ms"].to_numpy())

    def delay_ms(self) -> dict[str, float] | None:
        """Live input's source sample -> published intent time per prediction (its
        ``delay_ms`` column, :mod:`chatemg.session.live`): median, p95, max; None for a replay."""
        if "delay_ms" not in self.predictions or self.predictions.empty:
            return None
        return _spread(self.predictions["delay_ms"].to_numpy())


def _spread(values: np.ndarray) -> dict[str, float]:
    return {
        "median": float(np.median(values)),
        "p95": float(np.percentile(values, 95)),
        "max": float(values.max()),
    }


class Predictor:
    """The loop's state: :meth:`push` one stream sample, get the prediction row it completes.

    With ``stream`` (the bundle's causal preprocessing, :mod:`chatemg.data.causal`) each input
    sample goes through it first and the classifier sees only what it returns; without it the
    samples are the envelope the classifier takes. Replay and live input share this class.
    """

    def __init__(self, bundle: Bundle, every: int = 1, stream: CausalStream | None = None):
        if every < 1:
            raise BundleError(f"predictions every {every} steps: must be >= 1")
        self.bundle, self.every, self.stream = bundle, every, stream
        self.buffer: deque[np.ndarray] = deque(maxlen=bundle.window_length)
        self.decider = bundle.controller.start()
        self.state = int(Intent.RELAX)
        self.step = -1  # the index of the last envelope sample

    def push(self, sample: np.ndarray, label: int = int(Intent.NONE)) -> list[dict]:
        sample = np.asarray(sample)
        if sample.shape != (N_CHANNELS,):
            raise BundleError(
                f"the stream must have {N_CHANNELS} channels per step, got {sample.shape}"
            )
        rows = []
        for value in self.stream.push(sample) if self.stream is not None else [sample]:
            self.step += 1
            self.buffer.append(value)
            length = self.bundle.window_length
            if len(self.buffer) < length or (self.step - (length - 1)) % self.every:
                continue
            window = np.stack(self.buffer)[None]
            started = time.perf_counter()
            probabilities = self.bundle.predict_proba(window)[0]
            intent, confidence, decision = self.decider.push(probabilities)
            latency = (time.perf_counter() - started) * 1000.0
            self.state = orthosis_state(self.state, decision)
            rows.append(
                {
                    "step": self.step,
                    "time_s": self.step / SAMPLE_RATE_HZ,
                    "intent": intent,
                    "confidence": confidence,
                    "decision": decision,
                    "state": self.state,
                    "label": int(label),
                    "latency_ms": latency,
                    **dict(zip(PROBABILITY_COLUMNS, map(float, probabilities), strict=True)),
                }
            )
        return rows


def replay(
    bundle: Bundle,
    envelope: np.ndarray,
    labels: np.ndarray | None = None,
    every: int = 1,
    stream: CausalStream | None = None,
) -> StreamResult:
    """Stream ``envelope`` ``(T, 8)`` through ``bundle``, predicting every ``every`` steps.

    With ``stream`` the samples pass through it one by one (``envelope`` is then the stream's
    input, e.g. an unfiltered envelope; ``labels`` index its output samples).
    """
    envelope = np.asarray(envelope)
    length = bundle.window_length
    if envelope.ndim != 2 or envelope.shape[1] != N_CHANNELS:
        raise BundleError(
            f"the stream must have {N_CHANNELS} channels per step, got shape {envelope.shape}"
        )
    if len(envelope) < length:
        raise BundleError(
            f"the stream has {len(envelope)} steps, fewer than one window of {length}"
            f" ({length / SAMPLE_RATE_HZ:.2f} s at {SAMPLE_RATE_HZ} Hz)"
        )
    predictor = Predictor(bundle, every, stream)
    rows = []
    for sample in envelope:
        step = predictor.step + 1
        label = int(labels[step]) if labels is not None and step < len(labels) else Intent.NONE
        rows += predictor.push(sample, int(label))
    return StreamResult(pd.DataFrame(rows, columns=COLUMNS))


#: the probability columns of a prediction row, in intent order (relax, open, close)
PROBABILITY_COLUMNS = tuple(f"p_{Intent(int(k)).label}" for k in CLASSES)
COLUMNS = [
    "step", "time_s", "intent", "confidence", "decision", "state", "label", "latency_ms",
    *PROBABILITY_COLUMNS,
]  # fmt: skip
