"""The causal preprocessing: what a live stream can compute, one sample at a time.

The offline recipe (:mod:`chatemg.data.envelope`) looks ahead twice: the centred median filter
of 9 uses 4 future samples (40 ms at 100 Hz) for every output, and raw Myo data has its DC
removed with the whole file's mean. The causal recipe sees only past samples:

- :class:`CausalMedianFilter`: the median of the *last* ``kernel`` samples (before the
  ``kernel``-th sample the window is filled with the first sample). Its delay is
  ``(kernel - 1) / 2`` samples (4 samples, 40 ms, for the paper's 9): a step edge reaches the
  output that much later than through the centred filter.
- :class:`CausalMyoEnvelope`: :class:`~chatemg.data.envelope.MyoEnvelope` with the DC
  estimated by each channel's *cumulative running mean* (the mean of every raw sample so far,
  the current one included), which converges to the offline recipe's whole-file mean. The
  rest of that recipe (rectify, causal moving mean, decimate, gain) was causal already.

Both apply to a whole array (vectorised, for readers and benchmarks) and, through
:class:`CausalStream`, one input sample at a time (for a replayed or live stream); the two give
identical integers, so a recording's causal envelope is the one a live loop would have seen.
:func:`streamed_envelope` gets that envelope from a recording as the offline recipe read it,
where it can (the causal median is the centred one delayed), so a benchmark scores streams
causally without reading its data twice.
"""

from __future__ import annotations

from collections import deque
from dataclasses import asdict, dataclass
from typing import Any, Literal

import numpy as np

from chatemg.data.envelope import MedianFilter, MyoEnvelope
from chatemg.recording import N_CHANNELS, SAMPLE_RATE_HZ, VALUE_MAX, Recording


@dataclass(frozen=True)
class CausalMedianFilter:
    """Median of the last ``kernel`` samples per channel; delay ``(kernel - 1) / 2`` samples.

    ``edge="first"``: the first ``kernel - 1`` outputs fill the missing past with the first
    sample (the causal half of the offline filter's ``"nearest"``). Values are clipped to
    ``0..999`` first, as the offline filter does.
    """

    kernel: int = 9
    edge: Literal["first"] = "first"

    def __post_init__(self) -> None:
        if self.kernel < 1 or self.kernel % 2 == 0:
            raise ValueError(f"median kernel must be a positive odd integer, got {self.kernel}")
        if self.edge != "first":
            raise ValueError(f"a causal median filter's edge is 'first', got {self.edge!r}")

    @property
    def delay_samples(self) -> float:
        return (self.kernel - 1) / 2

    @property
    def delay_ms(self) -> float:
        return self.delay_samples * 1000.0 / SAMPLE_RATE_HZ

    def __call__(self, envelope: np.ndarray) -> np.ndarray:
        clipped = np.clip(np.asarray(envelope), 0, VALUE_MAX).astype(np.int16)
        if self.kernel == 1 or len(clipped) == 0:
            return clipped
        padded = np.concatenate([np.repeat(clipped[:1], self.kernel - 1, axis=0), clipped])
        windows = np.lib.stride_tricks.sliding_window_view(padded, self.kernel, axis=0)
        return np.median(windows, axis=-1).astype(np.int16)

    def from_centred(self, filtered: np.ndarray) -> np.ndarray:
        """This filter's output from the centred filter's (:class:`MedianFilter` of the same
        kernel, ``edge="nearest"``) on the same input, without the input: the centred output
        delayed by :attr:`delay_samples`, its first sample repeated before it. Exact: past the
        first ``kernel - 1`` steps both take the median of the same 9 samples, and before them
        the first sample fills a majority of either window."""
        filtered = np.asarray(filtered)
        return filtered[np.maximum(np.arange(len(filtered)) - int(self.delay_samples), 0)]

    def params(self) -> dict[str, Any]:
        return {**asdict(self), "causal": True}


#: How a causal conversion's parameters name its DC (:class:`CausalMyoEnvelope`).
RUNNING_DC = "cumulative running mean"


@dataclass(frozen=True)
class CausalMyoEnvelope(MyoEnvelope):
    """Raw Myo -> envelope with the DC as each channel's cumulative running mean (module doc)."""

    def dc(self, x: np.ndarray) -> np.ndarray:
        return np.cumsum(x, axis=0) / np.arange(1, len(x) + 1)[:, None]

    def params(self) -> dict[str, Any]:
        return {**asdict(self), "dc": RUNNING_DC}


#: the readers' raw Myo recipe (:class:`MyoEnvelope`'s defaults), for a stream of raw samples
MYO_ENVELOPE = MyoEnvelope().params()


def streamed_envelope(recording: Recording) -> np.ndarray | None:
    """The envelope a live stream of ``recording`` would have delivered, its own recipe made
    causal, computed from the recording as read (its metadata names the recipe):

    - median-filtered offline (the simulator, the authors' CSV, a raw conversion: kernel k,
      ``edge="nearest"``): :meth:`CausalMedianFilter.from_centred`;
    - filtered causally already (``edge="first"``), or not at all (kernel 1; no recipe
      recorded): the envelope as it is;
    - None where the stream needs the raw samples back: a raw Myo conversion whose DC is the
      whole file's mean, a zero-padded median (``edge="zeros"``).
    """
    meta = recording.meta
    conversion = meta.get("conversion", {})
    envelope = conversion.get("envelope")
    whole_file_dc = envelope is not None and envelope.get("remove_dc", True)
    if whole_file_dc and envelope.get("dc") != RUNNING_DC:
        return None
    median = conversion.get("median_filter") or {
        "kernel": meta.get("median_kernel", 1), "edge": meta.get("median_edge")
    }  # fmt: skip
    kernel, edge = int(median["kernel"]), median.get("edge")
    if kernel == 1 or edge == "first":
        return recording.envelope
    if edge == "nearest":
        return CausalMedianFilter(kernel).from_centred(recording.envelope)
    return None


def median_filter_of(params: dict[str, Any]) -> CausalMedianFilter:
    """The causal counterpart of a recorded median filter's parameters (kernel kept)."""
    return CausalMedianFilter(kernel=int(params.get("kernel", MedianFilter().kernel)))


def envelope_of(params: dict[str, Any]) -> CausalMyoEnvelope:
    """The causal counterpart of a recorded :class:`MyoEnvelope`'s parameters."""
    known = {"remove_dc", "statistic", "window", "decimation", "phase", "gain"}
    return CausalMyoEnvelope(**{k: v for k, v in params.items() if k in known})


@dataclass(frozen=True)
class StreamRecipe:
    """What a stream's samples are and how they become the classifier's envelope.

    ``input="envelope"``: 100 Hz envelope integers, unfiltered; the causal median filter of
    ``median_kernel`` applies. ``input="raw"``: 200 Hz raw Myo samples; ``envelope`` (a
    :class:`MyoEnvelope`'s parameters) with the running DC, then the median filter.
    """

    input: Literal["envelope", "raw"] = "envelope"
    median_kernel: int = 9
    envelope: dict[str, Any] | None = None

    def __post_init__(self) -> None:
        if self.input not in ("envelope", "raw"):
            raise ValueError(f"a stream's input is 'envelope' or 'raw', got {self.input!r}")
        CausalMedianFilter(self.median_kernel)

    @property
    def delay_ms(self) -> float:
        return CausalMedianFilter(self.median_kernel).delay_ms

    def params(self) -> dict[str, Any]:
        return asdict(self)

    @staticmethod
    def from_params(params: dict[str, Any]) -> StreamRecipe:
        return StreamRecipe(
            input=params.get("input", "envelope"),
            median_kernel=int(params.get("median_kernel", 9)),
            envelope=params.get("envelope"),
        )

    def apply(self, samples: np.ndarray) -> np.ndarray:
        """The whole input at once (vectorised; equal to :meth:`stream` step by step)."""
        x = np.asarray(samples)
        if self.input == "raw":
            x = envelope_of(self.envelope or {})(x)
        return CausalMedianFilter(self.median_kernel)(x)

    def stream(self) -> CausalStream:
        return CausalStream(self)


class CausalStream:
    """The recipe's state: :meth:`push` one input sample, get the envelope samples it completes
    (none or one), computed only from the samples pushed so far."""

    def __init__(self, recipe: StreamRecipe) -> None:
        self.recipe = recipe
        self._median: deque[np.ndarray] = deque(maxlen=recipe.median_kernel)
        self._count = 0
        if recipe.input == "raw":
            self._envelope = envelope_of(recipe.envelope or {})
            self._raw_sum = np.zeros(N_CHANNELS)
            self._rectified: deque[np.ndarray] = deque(maxlen=self._envelope.window + 1)
            self._rectified.append(np.zeros(N_CHANNELS))  # the cumulative sum before sample 0

    def push(self, sample: np.ndarray) -> list[np.ndarray]:
        sample = np.asarray(sample)
        if sample.shape != (N_CHANNELS,):
            raise ValueError(f"a stream sample has {N_CHANNELS} channels, got {sample.shape}")
        index = self._count
        self._count += 1
        if self.recipe.input == "raw":
            value = self._raw_envelope(sample.astype(np.float64), index)
            if value is None:
                return []
        else:
            value = sample
        clipped = np.clip(value, 0, VALUE_MAX).astype(np.int16)
        if not self._median:
            self._median.extend([clipped] * (self.recipe.median_kernel - 1))
        self._median.append(clipped)
        return [np.median(np.stack(self._median), axis=0).astype(np.int16)]

    def _raw_envelope(self, x: np.ndarray, index: int) -> np.ndarray | None:
        """The same arithmetic as the vectorised recipe, one row at a time (identical floats)."""
        e = self._envelope
        if e.remove_dc:
            self._raw_sum = self._raw_sum + x
            x = x - self._raw_sum / (index + 1)
        x = np.abs(x) if e.statistic == "mean" else x * x
        self._rectified.append(self._rectified[-1] + x)
        if index < e.phase or (index - e.phase) % e.decimation:
            return None
        span = len(self._rectified) - 1
        smoothed = (self._rectified[-1] - self._rectified[0]) / span
        if e.statistic == "rms":
            smoothed = np.sqrt(smoothed)
        return np.clip(np.rint(smoothed * e.gain), 0, VALUE_MAX)
