"""How generated continuations differ from the real ones, measure by measure, per channel.

The proper scores of :mod:`chatemg.generators.scoring.scores` say *whether* a generator is worse
than a random walk; these say *how* (docs/method.md section 8): a sampler whose continuations are
too smooth, too narrow, memoryless or pulled towards another level fails the energy score for
different reasons, and each reason has a different fix. Each measure is taken on the generated
part of the windows (steps ``prompt_length ..``) of the generated set and, as its ``_real``
twin, of the real continuations of the same prompts:

- ``level``: mean of the generated part minus the mean of the prompt's last ``tail`` steps
  (all of a shorter prompt; signed: a pull up or down from where the prompt left off);
  ``drift``: the rise of the least-squares line through the generated part, from its first
  step to its last;
- ``level_error``: paired, the mean absolute difference between a completion's level and its
  real continuation's, per channel; ``level_error_rolled`` is the same with the completion's
  channels rolled by one, the error a generator that mixed up the channels would make;
- ``std``: standard deviation over the generated steps, per window;
- ``ac1``, ``ac10`` (values) and ``ac1_changes``, ``ac10_changes`` (one-step changes):
  autocorrelation at lag 1 and 10, each window demeaned, pooled over windows (a negative
  ``ac10_changes`` is the reversion of a burst ten steps later);
- ``ks_changes``: two-sample Kolmogorov-Smirnov distance between the generated and the real
  one-step changes; ``step_size``: their mean absolute value; ``boundary_jump``: the size of
  the first one, from the last prompt step; ``step_size_ratio``: the generated ``step_size``
  over the real one (both means over channels; 1 when steps have the real size, NaN when the
  real continuations do not move);
- ``burst_rate``: the share of one-step changes whose absolute value exceeds
  :data:`BURST_FACTOR` times the real continuations' ``step_size`` of that channel, the same
  threshold for both sets, so that a generator whose steps are too small or too evenly sized
  bursts too rarely (real envelopes move in bursts; a Laplace distribution of changes has
  e^-3 = 5 % of them there, a Gaussian 1.7 %); NaN for a channel whose real continuations do
  not move;
- ``corr_distance`` (values) and ``corr_distance_changes``: Frobenius distance between the
  generated and the real cross-channel correlation matrices; ``cross_corr_changes`` (and its
  twin ``cross_corr_changes_real``): the mean off-diagonal correlation of the changes of one
  step (0 when channels move independently, as the plain rotation draws them);
- ``reversion`` (with the training pool's mean level per channel): the least-squares slope of
  ``level`` on the distance from the prompt's end to the pool's level, 0 when a continuation
  stays where the patient's prompt left off and 1 when it returns to the pool's level.

One-step changes are the ``T - prompt_length`` changes that made the generated values, the
first of them from the last prompt step. A measure undefined for a set (the autocorrelation of
a constant continuation, such as persistence's) is NaN.
"""

from __future__ import annotations

import numpy as np
from scipy.stats import ks_2samp

#: A one-step change is a burst when its size exceeds this many times the real continuations'
#: mean absolute change of its channel (``burst_rate``, the module doc).
BURST_FACTOR = 3.0

#: Measures that :func:`continuation_fidelity` also returns per channel, as ``<name>_per_channel``.
PER_CHANNEL = (
    "level_error", "std", "std_real", "step_size", "step_size_real",
    "ac1_changes", "ac1_changes_real", "burst_rate", "burst_rate_real",
)  # fmt: skip


def _channel_mean(values: np.ndarray) -> float:
    """Mean over the channels that have a value; NaN (without a warning) when none has."""
    finite = values[np.isfinite(values)]
    return float(finite.mean()) if finite.size else float("nan")


def _autocorrelation(series: np.ndarray, lag: int) -> np.ndarray:
    """Per channel ``(C,)``: lag-``lag`` autocorrelation of ``series`` ``(W, S, C)``, each
    window demeaned, products and squares pooled over windows (so short windows count by
    their steps, not as one noisy estimate each)."""
    if series.shape[1] <= lag:
        return np.full(series.shape[2], np.nan)
    d = series - series.mean(axis=1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return (d[:, :-lag] * d[:, lag:]).sum(axis=(0, 1)) / (d**2).sum(axis=(0, 1))


def _correlation(series: np.ndarray) -> np.ndarray:
    """``(C, C)`` cross-channel correlation of ``series`` ``(W, S, C)``, each window demeaned:
    how channels move together within a continuation, not how levels differ between windows."""
    d = series - series.mean(axis=1, keepdims=True)
    d = d.reshape(-1, d.shape[2])
    covariance = d.T @ d
    scale = np.sqrt(np.diag(covariance))
    with np.errstate(invalid="ignore", divide="ignore"):
        return covariance / np.outer(scale, scale)


def _off_diagonal_mean(matrix: np.ndarray) -> float:
    """The mean correlation between two different channels."""
    return float(matrix[~np.eye(len(matrix), dtype=bool)].mean())


def _burst_rate(changes: np.ndarray, threshold: np.ndarray) -> np.ndarray:
    """Per channel ``(C,)``: the share of ``changes`` ``(W, S, C)`` whose absolute value exceeds
    ``threshold`` ``(C,)``; NaN where the threshold is 0 (a channel the real set never moves)."""
    rate = (np.abs(changes) > threshold).mean(axis=(0, 1))
    return np.where(threshold > 0, rate, np.nan)


def _side(
    windows: np.ndarray, prompt_length: int, tail: int, pool_level: np.ndarray | None
) -> dict[str, np.ndarray]:
    """The per-channel measures of one set ``(W, T, C)``, with its windows' levels ``(W, C)``
    and its correlation matrices."""
    part = windows[:, prompt_length:]
    changes = np.diff(windows[:, prompt_length - 1 :], axis=1)
    levels = part.mean(axis=1)
    prompt_end = windows[:, prompt_length - tail : prompt_length].mean(axis=1)
    away = np.zeros_like(prompt_end) if pool_level is None else pool_level - prompt_end
    with np.errstate(invalid="ignore", divide="ignore"):
        reversion = ((levels - prompt_end) * away).sum(axis=0) / (away**2).sum(axis=0)
    steps = np.arange(part.shape[1]) - (part.shape[1] - 1) / 2
    slope = np.einsum("t,wtc->wc", steps, part) / (steps**2).sum()
    return {
        "levels": levels,
        "level": (levels - prompt_end).mean(axis=0),
        "reversion": reversion,
        "drift": (slope * (part.shape[1] - 1)).mean(axis=0),
        "std": part.std(axis=1).mean(axis=0),
        "ac1": _autocorrelation(part, 1),
        "ac10": _autocorrelation(part, 10),
        "ac1_changes": _autocorrelation(changes, 1),
        "ac10_changes": _autocorrelation(changes, 10),
        "boundary_jump": np.abs(changes[:, 0]).mean(axis=0),
        "step_size": np.abs(changes).mean(axis=(0, 1)),
        "changes": changes,
        "corr": _correlation(part),
        "corr_changes": _correlation(changes),
    }


#: Measures taken on each set alone, reported for the generated set and as ``<name>_real``.
TWINNED = (
    "level", "reversion", "drift", "std", "ac1", "ac10", "ac1_changes", "ac10_changes",
    "boundary_jump", "step_size",
)  # fmt: skip


def continuation_fidelity(
    real: np.ndarray,
    generated: np.ndarray,
    prompt_length: int,
    tail: int = 10,
    pool_level: np.ndarray | None = None,
) -> dict[str, float | np.ndarray]:
    """The measures of the module doc: generated continuations against the real ones.

    ``real`` is ``(N, T, C)``; ``generated`` is ``(N, m, T, C)``, ``m`` completions of each
    real window's prompt (or ``(N, T, C)`` for one each). Scalars are means over channels;
    the measures of :data:`PER_CHANNEL` are also given per channel (``<name>_per_channel``).
    ``reversion`` and its twin need ``pool_level`` ``(C,)``, the mean level of the
    generator's training chunks (NaN without it).
    """
    real = np.asarray(real, dtype=np.float64)
    generated = np.asarray(generated, dtype=np.float64)
    if generated.ndim == 3:
        generated = generated[:, None]
    if real.ndim != 3 or generated.shape[:1] + generated.shape[2:] != real.shape:
        raise ValueError(
            f"real must be (N, T, C) and generated (N, m, T, C) alike, got {real.shape} and"
            f" {generated.shape}"
        )
    if tail < 1 or not 1 <= prompt_length < real.shape[1] - 1:
        raise ValueError(
            f"need tail >= 1 (got {tail}), a prompt and two generated steps in windows of"
            f" {real.shape[1]} (prompt_length {prompt_length})"
        )
    tail = min(tail, prompt_length)
    m = generated.shape[1]
    made = _side(generated.reshape(-1, *real.shape[1:]), prompt_length, tail, pool_level)
    actual = _side(real, prompt_length, tail, pool_level)
    paired = np.repeat(actual["levels"], m, axis=0)  # (N m, C), completion by completion
    channels = {name: made[name] for name in TWINNED}
    channels |= {f"{name}_real": actual[name] for name in TWINNED}
    channels["level_error"] = np.abs(made["levels"] - paired).mean(axis=0)
    channels["level_error_rolled"] = np.abs(np.roll(made["levels"], 1, axis=1) - paired).mean(
        axis=0
    )
    threshold = BURST_FACTOR * actual["step_size"]  # the real set's, for both sets
    channels["burst_rate"] = _burst_rate(made["changes"], threshold)
    channels["burst_rate_real"] = _burst_rate(actual["changes"], threshold)
    channels["ks_changes"] = np.array(
        [
            ks_2samp(made["changes"][..., c].ravel(), actual["changes"][..., c].ravel()).statistic
            for c in range(real.shape[2])
        ]
    )
    out: dict[str, float | np.ndarray] = {k: _channel_mean(v) for k, v in channels.items()}
    out |= {f"{name}_per_channel": channels[name] for name in PER_CHANNEL}
    out["corr_distance"] = float(np.linalg.norm(made["corr"] - actual["corr"]))
    out["corr_distance_changes"] = float(
        np.linalg.norm(made["corr_changes"] - actual["corr_changes"])
    )
    out["cross_corr_changes"] = _off_diagonal_mean(made["corr_changes"])
    out["cross_corr_changes_real"] = _off_diagonal_mean(actual["corr_changes"])
    real_step = out["step_size_real"]
    out["step_size_ratio"] = out["step_size"] / real_step if real_step > 0 else float("nan")
    return out
