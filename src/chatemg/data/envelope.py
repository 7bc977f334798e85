"""From raw Myo samples to the paper's envelope, and the median filter every model sees.

The paper's data are 100 Hz amplitude envelopes binned to 0..999. Public Myo datasets ship
raw 200 Hz int8 samples instead, so :class:`MyoEnvelope` converts them deterministically with
the recipe measured against the authors' released recording (docs/data.md, "Envelope").
:class:`MedianFilter` is the paper's last preprocessing step for every source. Both are frozen
dataclasses whose fields are the whole parameter set, so a run can record exactly what it used.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any, Literal

import numpy as np
from scipy import ndimage

from chatemg.recording import VALUE_MAX


@dataclass(frozen=True)
class MyoEnvelope:
    """Raw Myo (200 Hz, int8 values) -> 100 Hz envelope integers in ``0..999``.

    Steps, each a field: subtract each channel's mean (``remove_dc``); rectify; causal moving
    ``statistic`` (mean of ``|x|`` or RMS) over ``window`` samples, averaging over the samples
    available at the start instead of padding with zeros, so a file's first 100 ms do not dip;
    keep every ``decimation``-th sample starting at ``phase``; multiply by ``gain``; round to
    nearest (half to even) and clip to ``0..999``.
    """

    remove_dc: bool = True
    statistic: Literal["mean", "rms"] = "mean"
    window: int = 20
    decimation: int = 2
    phase: int = 1
    gain: float = 11.0

    def __post_init__(self) -> None:
        if self.statistic not in ("mean", "rms"):
            raise ValueError(f"statistic must be 'mean' or 'rms', got {self.statistic!r}")
        if self.window < 1 or self.decimation < 1 or not 0 <= self.phase < self.decimation:
            raise ValueError("need window >= 1, decimation >= 1 and 0 <= phase < decimation")

    def __call__(self, raw: np.ndarray) -> np.ndarray:
        x = np.asarray(raw, dtype=np.float64)
        if self.remove_dc:
            x = x - self.dc(x)
        x = np.abs(x) if self.statistic == "mean" else x * x
        smoothed = causal_moving_mean(x, self.window)
        if self.statistic == "rms":
            smoothed = np.sqrt(smoothed)
        decimated = smoothed[self.phase :: self.decimation]
        return np.clip(np.rint(decimated * self.gain), 0, VALUE_MAX).astype(np.int16)

    def dc(self, x: np.ndarray) -> np.ndarray:
        """The DC estimate subtracted from ``x``: each channel's mean over the whole file."""
        return x.mean(axis=0, keepdims=True)

    def params(self) -> dict[str, Any]:
        return asdict(self)


def causal_moving_mean(x: np.ndarray, window: int) -> np.ndarray:
    """Mean of the last ``window`` rows at each row (fewer at the start), per column."""
    cumulative = np.vstack([np.zeros((1, x.shape[1])), np.cumsum(x, axis=0)])
    stop = np.arange(1, x.shape[0] + 1)
    start = np.maximum(stop - window, 0)
    return (cumulative[stop] - cumulative[start]) / (stop - start)[:, None]


@dataclass(frozen=True)
class MedianFilter:
    """The paper's median filter along time, per channel (kernel 9 by default).

    ``edge="nearest"`` repeats the edge samples; ``edge="zeros"`` pads with zeros as
    ``scipy.signal.medfilt`` in the reference code does, which pulls the first and last
    ``kernel // 2`` samples of every file towards 0 - an artefact a classifier could learn
    at the joints of stitched files, hence not the default. Values are clipped to ``0..999``
    before filtering, as the reference code does.
    """

    kernel: int = 9
    edge: Literal["nearest", "zeros"] = "nearest"

    def __post_init__(self) -> None:
        if self.kernel < 1 or self.kernel % 2 == 0:
            raise ValueError(f"median kernel must be a positive odd integer, got {self.kernel}")
        if self.edge not in ("nearest", "zeros"):
            raise ValueError(f"edge must be 'nearest' or 'zeros', got {self.edge!r}")

    def __call__(self, envelope: np.ndarray) -> np.ndarray:
        clipped = np.clip(np.asarray(envelope), 0, VALUE_MAX).astype(np.int16)
        if self.kernel == 1:
            return clipped
        mode = "nearest" if self.edge == "nearest" else "constant"
        return ndimage.median_filter(clipped, size=(self.kernel, 1), mode=mode, cval=0)

    def params(self) -> dict[str, Any]:
        return asdict(self)
