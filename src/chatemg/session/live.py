"""Live input: a Lab Streaming Layer EMG stream through a bundle, predictions back out on LSL.

The inlet is resolved by name (``resolve_timeout``); its samples (8 channels: unfiltered
100 Hz envelope integers, or with ``raw=True`` 200 Hz raw Myo samples) go through the bundle's
causal preprocessing one at a time (:meth:`Bundle.stream_recipe`, as a causal replay does) and
the same :class:`~chatemg.session.stream.Predictor`. A stream that cannot be found, or sends
nothing for ``silence_timeout`` seconds from the start, is a :class:`LiveError`; one that falls
silent later ends the loop with a warning. pylsl is the optional extra ``chatemg[lsl]``.

What the loop does to keep out of the way (:func:`pump`):

- **No wait of its own.** It takes what the inlet holds without blocking
  (``pull_chunk(timeout=0.0)``) and, when nothing is there, waits for the next sample with
  ``pull_sample``, which returns the moment one arrives (at most :data:`POLL_S`, to check its
  bounds). liblsl's ``pull_chunk`` with a timeout would instead fill the chunk until the timeout
  ran out, which at 100 Hz delayed every intent by tens of ms (benchmarks/lsl_loopback.md,
  the loop before issue 50).
- **One clock.** The source's stamps are mapped to this machine's LSL clock
  (``pylsl.local_clock()``) by the inlet's ``time_correction()`` (the offset between the two
  clocks, estimated by liblsl in the background; read again every
  :data:`TIME_CORRECTION_EVERY_S` seconds), so the published stamps mean the same on every
  machine that reads them.
- **Rounding.** An envelope stream's values are rounded to the nearest integer (an LSL float
  channel may carry 12.999 for 13, which ``int`` would make 12); raw Myo samples go through
  the envelope recipe as they come, which rounds at its end.
- **Published at once**, each prediction on the outlet ``<name>-intent``: 5 float32 channels
  :data:`OUTLET_CHANNELS` (intent, orthosis state, the classifier's probabilities of relax,
  open, close; labelled in the stream's ``desc/channels``), irregular rate, stamped with the
  local-clock time of the sample that completed its window.

Each prediction row adds to the replay's columns ``lsl_time`` (that stamp), ``source_time``
(the same in the source's clock) and ``delay_ms``: this machine's clock when the intent was
published, minus ``lsl_time``, the source sample -> published intent delay (the classifier's
own ``latency_ms`` included).
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from typing import Any

import numpy as np
import pandas as pd

from chatemg.errors import ChatEMGError
from chatemg.recording import N_CHANNELS
from chatemg.session.bundle import Bundle
from chatemg.session.stream import COLUMNS, PROBABILITY_COLUMNS, Predictor, StreamResult

INTENT_SUFFIX = "-intent"
#: the outlet's float32 channels, in order
OUTLET_CHANNELS = ("intent", "state", *PROBABILITY_COLUMNS)
#: a live prediction row's columns: the replay's, then the stamps and the delay
LIVE_COLUMNS = [*COLUMNS, "lsl_time", "source_time", "delay_ms"]
POLL_S = 0.1  # the longest one wait for the next sample lasts before the bounds are checked
TIME_CORRECTION_EVERY_S = 1.0  # how often the clock offset is read again from the inlet
#: An ``lsl_api.cfg`` (``$LSLAPICFG``) that keeps liblsl on this machine: no IPv6, streams
#: resolved on the loopback only, so a test or a loopback benchmark neither sees nor disturbs
#: the streams of a lab's network.
MACHINE_ONLY_CONFIG = """\
[ports]
IPv6 = disable
[multicast]
ResolveScope = machine
[lab]
KnownPeers = {127.0.0.1}
"""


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


def outlet_info(pylsl: Any, name: str) -> Any:
    """The ``<name>-intent`` stream: :data:`OUTLET_CHANNELS` as float32, labelled."""
    info = pylsl.StreamInfo(
        name + INTENT_SUFFIX, "Intent", len(OUTLET_CHANNELS), pylsl.IRREGULAR_RATE, "float32",
        f"chatemg-{name}",
    )  # fmt: skip
    channels = info.desc().append_child("channels")
    for label in OUTLET_CHANNELS:
        channels.append_child("channel").append_child_value("label", label)
    return info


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
    outlet = pylsl.StreamOutlet(outlet_info(pylsl, name))
    predictor = Predictor(bundle, every, bundle.stream_recipe(raw=raw).stream())
    try:
        inlet.open_stream(timeout=resolve_timeout)
        rows = pump(
            inlet, outlet, predictor, pylsl.local_clock, name=name, raw=raw,
            silence_timeout=silence_timeout, max_seconds=max_seconds, max_samples=max_samples,
            correction_timeout=resolve_timeout,
        )  # fmt: skip
    finally:
        inlet.close_stream()
    return StreamResult(pd.DataFrame(rows, columns=LIVE_COLUMNS))


def pump(
    inlet: Any,
    outlet: Any,
    predictor: Predictor,
    clock: Callable[[], float],
    *,
    name: str,
    raw: bool = False,
    silence_timeout: float = 5.0,
    max_seconds: float | None = None,
    max_samples: int | None = None,
    correction_timeout: float = 5.0,
) -> list[dict]:
    """The loop (module doc): ``inlet``'s samples through ``predictor``, each prediction
    published on ``outlet`` at once; ``clock`` is this machine's LSL clock. Returns the rows."""
    offset = _ClockOffset(inlet, name, correction_timeout, clock)
    rows: list[dict] = []
    received = 0
    started = last = clock()
    while max_samples is None or received < max_samples:
        now = clock()
        if max_seconds is not None and now - started >= max_seconds:
            break
        want = 1024 if max_samples is None else min(1024, max_samples - received)
        chunk, stamps = inlet.pull_chunk(timeout=0.0, max_samples=want)
        if not chunk:  # nothing buffered: wait for the next sample, returned as it arrives
            wait = POLL_S if max_seconds is None else min(POLL_S, started + max_seconds - now)
            sample, stamp = inlet.pull_sample(timeout=max(wait, 0.0))
            if sample is None:
                if clock() - last < silence_timeout:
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
            chunk, stamps = [sample], [stamp]
        last = clock()
        correction = offset.at(last)
        for sample, stamp in zip(chunk, stamps, strict=True):
            received += 1
            for row in predictor.push(input_sample(sample, raw)):
                local = stamp + correction
                values = [row["intent"], row["state"], *(row[c] for c in PROBABILITY_COLUMNS)]
                outlet.push_sample(values, local)
                delay = (clock() - local) * 1000.0
                rows.append({**row, "lsl_time": local, "source_time": stamp, "delay_ms": delay})
    return rows


def input_sample(sample: Any, raw: bool = False) -> np.ndarray:
    """An LSL sample as the stream recipe takes it: an envelope's values rounded to the
    nearest integer, raw samples as float64."""
    values = np.asarray(sample, dtype=np.float64)
    return values if raw else np.rint(values)


class _ClockOffset:
    """The inlet's ``time_correction()``: read once (waiting up to ``timeout`` s for liblsl's
    first estimate), then again every :data:`TIME_CORRECTION_EVERY_S` s without waiting. No
    estimate yet is one warning, and 0 (the two clocks taken as one) until there is one."""

    def __init__(self, inlet: Any, name: str, timeout: float, clock: Callable[[], float]):
        self.inlet, self.value = inlet, 0.0
        if not self._read(timeout):
            warnings.warn(
                f"LSL stream {name!r} answered no clock query within {timeout:g} s; its stamps"
                " are taken as this machine's until it does",
                stacklevel=3,
            )
        self.read_at = clock()

    def at(self, now: float) -> float:
        """The offset to add to a source stamp, read again when it is due."""
        if now - self.read_at >= TIME_CORRECTION_EVERY_S:
            self._read(0.0)
            self.read_at = now
        return self.value

    def _read(self, timeout: float) -> bool:
        try:
            self.value = float(self.inlet.time_correction(timeout=timeout))
        except RuntimeError:  # pylsl's TimeoutError and LostError: keep the last estimate
            return False
        return True
