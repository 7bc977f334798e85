"""How close synthetic windows are to real ones (METHOD.md section 8), in plain numpy.

Protocol: prompt the generator with the first ``prompt_length`` steps of a real window and
generate the rest; score only the generated part. :func:`persistence_forecast` is the floor any
generator must beat: it "generates" by repeating the last prompt step.
"""

from __future__ import annotations

import numpy as np

from chatemg.recording import VALUE_MAX


def _windows(x: np.ndarray) -> np.ndarray:
    x = np.asarray(x, dtype=np.float64)
    if x.ndim == 2:
        x = x[None]
    if x.ndim != 3:
        raise ValueError(f"windows must be (N, T, C) or (T, C), got shape {x.shape}")
    return x


def nrmse(
    real: np.ndarray,
    generated: np.ndarray,
    prompt_length: int = 150,
    value_range: float = float(VALUE_MAX),
) -> np.ndarray:
    """Normalised RMSE per window, shape (N,); report the mean over windows.

    For each window: the RMSE over steps ``prompt_length ..`` and all channels, divided by
    ``value_range`` (default 999, the full token range, so 0.05 means 5% of the scale). Per
    window then averaged, as the reference code's ``compute_mse``; a window of shape (T, C)
    counts as N = 1.
    """
    real, generated = _windows(real), _windows(generated)
    if real.shape != generated.shape:
        raise ValueError(f"real {real.shape} and generated {generated.shape} differ in shape")
    if not 0 <= prompt_length < real.shape[1]:
        raise ValueError(f"prompt_length {prompt_length} leaves no generated steps")
    err = generated[:, prompt_length:] - real[:, prompt_length:]
    return np.sqrt(np.mean(err**2, axis=(1, 2))) / value_range


def persistence_forecast(windows: np.ndarray, prompt_length: int) -> np.ndarray:
    """Windows with every step from ``prompt_length`` on replaced by step ``prompt_length - 1``."""
    x = np.array(windows, copy=True)
    if x.ndim not in (2, 3) or not 1 <= prompt_length <= x.shape[-2]:
        raise ValueError("need (N, T, C) or (T, C) windows and 1 <= prompt_length <= T")
    x[..., prompt_length:, :] = x[..., prompt_length - 1 : prompt_length, :]
    return x
