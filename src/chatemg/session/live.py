"""Live input: a Lab Streaming Layer EMG stream through a bundle, predictions back out on LSL.

The inlet is resolved by name (``resolve_timeout``); its samples (8 channels: unfiltered
100 Hz envelope integers, or with ``raw=True`` 200 Hz raw Myo samples) go through the bundle's
causal preprocessing one at a time (:meth:`Bundle.stream_recipe`, as a causal replay does) and
the same :class:`~chatemg.session.stream.Predictor`. Each prediction is published at once on an
outlet ``<name>-intent`` (2 int32 channels: intent, orthosis state; irregular rate; stamped
with the LSL time of the sample that completed its window). A stream that cannot be found, or
sends nothing for ``silence_timeout`` seconds from the start, is a :class:`LiveError`; one that
falls silent later ends the loop with a warning. pylsl is the optional extra ``chatemg[lsl]``.
"""

from __future__ import annotations

import time
import warnings
from typing import Any

import numpy as np
import pandas as pd

from chatemg.errors import ChatEMGError
from chatemg.recording import N_CHANNELS
from chatemg.session.bundle import Bundle
from chatemg.session.stream import COLUMNS, Predictor, StreamResult

INTENT_SUFFIX = "-intent"


class LiveError(ChatEMGError):
    """A live stream that cannot be read: pylsl missing, no such stream, or a silent one."""


def import_pylsl() -> Any:
    try:
        import pylsl
    except (ImportError, RuntimeError, OSError) as exc:  # RuntimeError: liblsl not found
        raise LiveError(
            f"live input needs pylsl and its liblsl ({type(exc).__name__}: {exc});"
            " install it with pip install 'chatemg[lsl]'"
        ) from None
    return pylsl


def run_lsl(
    bundle: Bundle,
    name: str,
    *,
    every: int = 1,
    raw: bool = False,
    resolve_timeout: float = 5.0,
    silence_timeout: float = 5.0,
    max_seconds: float | None = None,
    max_samples: int | None = None,
) -> StreamResult:
    """Predict from LSL stream ``name`` until ``max_seconds``/``max_samples`` or silence."""
    pylsl = import_pylsl()
    found = pylsl.resolve_byprop("name", name, minimum=1, timeout=resolve_timeout)
    if not found:
        raise LiveError(f"no LSL stream named {name!r} found within {resolve_timeout:g} s")
    info = found[0]
    if info.channel_count() != N_CHANNELS:
        raise LiveError(
            f"LSL stream {name!r} has {info.channel_count()} channels, expected {N_CHANNELS}"
        )
    inlet = pylsl.StreamInlet(info, max_buflen=360)
    outlet = pylsl.StreamOutlet(
        pylsl.StreamInfo(
            name + INTENT_SUFFIX, "Intent", 2, pylsl.IRREGULAR_RATE, "int32", f"chatemg-{name}"
        )
    )
    predictor = Predictor(bundle, every, bundle.stream_recipe(raw=raw).stream())
    rows: list[dict] = []
    received = 0
    started = last = time.monotonic()
    try:
        inlet.open_stream(timeout=resolve_timeout)
        while max_samples is None or received < max_samples:
            now = time.monotonic()
            if max_seconds is not None and now - started >= max_seconds:
                break
            want = 1024 if max_samples is None else min(1024, max_samples - received)
            chunk, stamps = inlet.pull_chunk(timeout=0.1, max_samples=want)
            if not chunk:
                if now - last < silence_timeout:
                    continue
                if received == 0:
                    raise LiveError(
                        f"LSL stream {name!r} sent no sample within {silence_timeout:g} s"
                    )
                warnings.warn(
                    f"LSL stream {name!r} silent for {silence_timeout:g} s after"
                    f" {received} samples; stopping",
                    stacklevel=2,
                )
                break
            last = time.monotonic()
            for sample, stamp in zip(chunk, stamps, strict=True):
                received += 1
                for row in predictor.push(np.asarray(sample)):
                    outlet.push_sample([row["intent"], row["state"]], stamp)
                    rows.append({**row, "lsl_time": stamp})
    finally:
        inlet.close_stream()
    return StreamResult(pd.DataFrame(rows, columns=[*COLUMNS, "lsl_time"]))
