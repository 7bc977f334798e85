"""Replaying a recording through a bundle as a device would: one 100 Hz step at a time.

The classifier sees the last ``window_length`` samples whenever a prediction is due (every
``every`` steps) and its intent drives the orthosis by the paper's rule: *open* opens, *close*
closes, *relax* holds the previous state. Each prediction is timed on its own, as on a
device, so the latency is the one a patient would feel (plus the window's own length).
"""

from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass

import numpy as np
import pandas as pd

from chatemg.intents import Intent
from chatemg.recording import N_CHANNELS, SAMPLE_RATE_HZ
from chatemg.session.bundle import Bundle, BundleError


def orthosis_state(previous: Intent, intent: Intent) -> Intent:
    """Open -> open, close -> close, relax -> keep the previous state."""
    return previous if intent == Intent.RELAX else intent


@dataclass(frozen=True)
class StreamResult:
    """Per-prediction rows (step, time, intent, state, label, latency) and their summary."""

    predictions: pd.DataFrame

    @property
    def accuracy(self) -> float | None:
        """Intent accuracy against the labels at the predicted steps (None without labels)."""
        labelled = self.predictions[self.predictions["label"] != int(Intent.NONE)]
        if labelled.empty:
            return None
        return float((labelled["intent"] == labelled["label"]).mean())

    def latency_ms(self) -> dict[str, float]:
        values = self.predictions["latency_ms"].to_numpy()
        return {
            "median": float(np.median(values)),
            "p95": float(np.percentile(values, 95)),
            "max": float(values.max()),
        }


def replay(
    bundle: Bundle,
    envelope: np.ndarray,
    labels: np.ndarray | None = None,
    every: int = 1,
) -> StreamResult:
    """Stream ``envelope`` ``(T, 8)`` through ``bundle``, predicting every ``every`` steps."""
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
    if every < 1:
        raise BundleError(f"predictions every {every} steps: must be >= 1")
    buffer: deque[np.ndarray] = deque(maxlen=length)
    state = Intent.RELAX
    rows = []
    for step, sample in enumerate(envelope):
        buffer.append(sample)
        if len(buffer) < length or (step - (length - 1)) % every:
            continue
        window = np.stack(buffer)[None]
        started = time.perf_counter()
        intent = Intent(int(bundle.predict(window)[0]))
        latency = (time.perf_counter() - started) * 1000.0
        state = orthosis_state(state, intent)
        rows.append(
            {
                "step": step,
                "time_s": step / SAMPLE_RATE_HZ,
                "intent": int(intent),
                "state": int(state),
                "label": int(labels[step]) if labels is not None else int(Intent.NONE),
                "latency_ms": latency,
            }
        )
    return StreamResult(pd.DataFrame(rows))
