"""LDA on per-channel time-domain features of the window: myoelectric control's usual baseline.

Where :class:`~chatemg.classifiers.linear.LDAClassifier` sees the 2048 raw values of a 256-step
window, this one sees a handful of numbers per channel, by LibEMG's names, computed on the
envelope as recorded (``0..999``) over the window's ``L`` steps ``x_1..x_L``:

- ``MAV`` mean absolute value, ``mean |x_i|`` (the envelope is never negative: its mean value);
- ``RMS`` root mean square, ``sqrt(mean x_i^2)``;
- ``WL`` waveform length, ``sum |x_{i+1} - x_i|``;
- ``SSC`` slope sign changes, how many ``i`` in ``2..L-1`` have
  ``(x_i - x_{i-1}) * (x_i - x_{i+1}) >= ssc_threshold`` (LibEMG's rule). The default threshold
  1 counts a turn of the integer envelope (a peak or a trough of at least one unit on both
  sides) and no flat stretch, which LibEMG's threshold 0 would count at every step.

The feature vector is feature-major, ``[MAV ch0..ch7, RMS ch0..ch7, ...]`` in the order of
``features``. Features of very different scales are fine: the shrinkage solver standardises
them before its Ledoit-Wolf estimate, and the svd solver is scale-free.

*Fine-tune* is the raw LDA's mean-adaptive LDA (:mod:`chatemg.classifiers.linear`), carried out
in feature space: the pooled within-class covariance of the pre-training and support features,
each recording centred on its own class means, and the class means and priors of the support
set. It suits features even better than raw windows: a new session or electrode shift moves
each channel's amplitude features (MAV, RMS, WL) more than their spread within an intent, and
a covariance of 32 features is well estimated from a support set.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from chatemg.classifiers.linear import LDAClassifier

#: The features this module computes, by LibEMG's names.
FEATURES = ("MAV", "RMS", "WL", "SSC")


def mav(x: np.ndarray) -> np.ndarray:
    """Mean absolute value per window and channel: ``(N, L, C)`` -> ``(N, C)``."""
    return np.abs(x).mean(axis=1)


def rms(x: np.ndarray) -> np.ndarray:
    """Root mean square per window and channel."""
    return np.sqrt(np.square(x).mean(axis=1))


def wl(x: np.ndarray) -> np.ndarray:
    """Waveform length per window and channel: the summed absolute step-to-step change."""
    return np.abs(np.diff(x, axis=1)).sum(axis=1)


def ssc(x: np.ndarray, threshold: float = 1.0) -> np.ndarray:
    """Slope sign changes per window and channel (LibEMG's rule, see module doc)."""
    turn = (x[:, 1:-1] - x[:, :-2]) * (x[:, 1:-1] - x[:, 2:])
    return (turn >= threshold).sum(axis=1).astype(np.float64)


def window_features(
    x: np.ndarray, features: tuple[str, ...] = FEATURES, ssc_threshold: float = 1.0
) -> np.ndarray:
    """Windows ``(N, L, C)`` to feature rows ``(N, len(features) * C)``, feature-major."""
    x = np.asarray(x, dtype=np.float64)
    compute = {
        "MAV": mav,
        "RMS": rms,
        "WL": wl,
        "SSC": lambda w: ssc(w, ssc_threshold),
    }
    return np.concatenate([compute[name](x) for name in features], axis=1)


@dataclass
class FeatureLDAClassifier(LDAClassifier):
    """LDA on per-channel window features (``features``, by LibEMG's names); the raw LDA's
    solvers and mean-adaptive *Fine-tune* (see module doc)."""

    features: tuple[str, ...] = FEATURES
    ssc_threshold: float = 1.0

    def __post_init__(self) -> None:
        super().__post_init__()
        self.features = tuple(str(name).upper() for name in self.features)
        unknown = sorted(set(self.features) - set(FEATURES))
        if unknown or not self.features or len(set(self.features)) != len(self.features):
            raise ValueError(
                f"features must be distinct names among {list(FEATURES)}, got {list(self.features)}"
            )

    def _features(self, x: np.ndarray) -> np.ndarray:
        return window_features(x, self.features, self.ssc_threshold)
