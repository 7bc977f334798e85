"""Proper scores for generators and the simple baselines any reader understands.

NRMSE of one sampled continuation (:func:`nrmse`) carries the variance of
both the sample and the real continuation, so a perfect sampler scores about sqrt(2) times a
point forecast at the conditional mean and cannot "beat persistence". The scores here can be
minimised by the true distribution:

- :func:`step_change_floor` fits the "last value + one-step-change histogram" predictor on
  training chunks; :meth:`StepChangeFloor.nll` is its cross-entropy per predicted value, the
  number a next-value model's teacher-forced loss must go below to have learned anything past
  "the next value is near the current one".
- :func:`energy_score` (Gneiting & Raftery 2007) of ``m`` completions per prompt, a proper
  scoring rule for multivariate forecasts: ``E||G - R|| - 1/2 E||G - G'||``. A point forecast
  has no second term, so its score is its plain distance.
- Baseline samplers on the same prompts: :func:`random_walk` (real one-step changes of the
  training chunks added to the last prompt step) and :func:`nearest_continuations` (the real
  continuations of the training windows whose prompts are closest). Persistence is
  :func:`persistence_forecast`, which "generates" by repeating the last prompt step.

Every function is plain numpy and works on windows ``(N, T, 8)`` of integers ``0..999``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.special import logsumexp

from chatemg.paper import PROMPT_LENGTH
from chatemg.protocol.windows import chunk_windows
from chatemg.recording import VALUE_MAX

N_VALUES = VALUE_MAX + 1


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
    prompt_length: int = PROMPT_LENGTH,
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


def _changes(chunks: Sequence[np.ndarray]) -> np.ndarray:
    """Every one-step change ``x[t + 1] - x[t]`` of the chunks, rows of all channels."""
    parts = [np.diff(np.asarray(c, dtype=np.int64), axis=0) for c in chunks if len(c) > 1]
    if not parts:
        raise ValueError("no chunk of two or more samples to take one-step changes from")
    return np.concatenate(parts)


@dataclass(frozen=True)
class StepChangeFloor:
    """``p(next = v | last = u)`` from a histogram of one-step changes, truncated to 0..999.

    ``table[u, v]`` holds ``log p(v | u)``. Add-``alpha`` smoothing over every change
    ``-999..999`` keeps a change never seen in training at a finite (large) loss.
    """

    table: np.ndarray  # (1000, 1000) log-probabilities

    def nll(self, chunks: Sequence[np.ndarray]) -> float:
        """Cross-entropy (nats) per predicted value: every step after the first, all channels."""
        total, count = 0.0, 0
        for chunk in chunks:
            x = np.asarray(chunk, dtype=np.int64)
            if len(x) < 2:
                continue
            total -= float(self.table[x[:-1], x[1:]].sum())
            count += x[1:].size
        if not count:
            raise ValueError("no chunk of two or more samples to score")
        return total / count


def step_change_log_probs(chunks: Sequence[np.ndarray], alpha: float = 1.0) -> np.ndarray:
    """``(2 * 1000 - 1,)`` log-probabilities of the one-step changes ``-999..999`` of
    ``chunks`` (all channels pooled, as rotations pool them), add-``alpha`` smoothed."""
    if alpha <= 0:
        raise ValueError(f"alpha must be > 0 so unseen changes keep a finite loss, got {alpha}")
    deltas = _changes(chunks).ravel()
    counts = np.bincount(deltas + VALUE_MAX, minlength=2 * VALUE_MAX + 1) + alpha
    return np.log(counts) - np.log(counts.sum())


def step_change_floor(chunks: Sequence[np.ndarray], alpha: float = 1.0) -> StepChangeFloor:
    """The floor predictor fitted on ``chunks``: :func:`step_change_log_probs`, renormalised
    over the changes that stay inside 0..999 from each last value."""
    log_probs = step_change_log_probs(chunks, alpha)
    values = np.arange(N_VALUES)
    table = log_probs[values[None, :] - values[:, None] + VALUE_MAX]  # (u, v): log p(v - u)
    return StepChangeFloor(table - logsumexp(table, axis=1, keepdims=True))


#: How far back-to-back changes are told apart: previous changes -20..20 (41 bins, the outer
#: two holding every larger one), enough for the 3-5 value steps of a burst.
MOMENTUM_REACH = 20


@dataclass(frozen=True)
class MomentumFloor:
    """``p(next = v | last = u, previous change)``: a two-step Markov chain over the changes.

    ``log_probs[b]`` holds the log-probabilities of the changes ``-999..999`` after a previous
    change in bin ``b`` (the change plus ``reach``, clipped to ``0..2 reach``); the last row is
    the plain change histogram, which predicts a chunk's first change (it has no previous
    one). ``log_norm[b, u]`` renormalises row ``b`` over the changes that stay inside 0..999
    from ``u``, as :func:`step_change_floor` does.
    """

    log_probs: np.ndarray  # (2 reach + 2, 1999)
    log_norm: np.ndarray  # (2 reach + 2, 1000)

    def nll(self, chunks: Sequence[np.ndarray]) -> float:
        """Cross-entropy (nats) per predicted value, on the positions :meth:`StepChangeFloor.nll`
        scores (every step after the first, all channels): the two floors compare directly."""
        reach = (len(self.log_probs) - 2) // 2
        total, count = 0.0, 0
        for chunk in chunks:
            x = np.asarray(chunk, dtype=np.int64)
            if len(x) < 2:
                continue
            if x.min() < 0 or x.max() > VALUE_MAX:
                raise ValueError(f"values must lie in 0..{VALUE_MAX}, got {x.min()}..{x.max()}")
            rows = np.full(x[1:].shape, len(self.log_probs) - 1)
            rows[1:] = np.clip(np.diff(x[:-1], axis=0), -reach, reach) + reach
            last, following = x[:-1], x[1:]
            scores = self.log_probs[rows, following - last + VALUE_MAX] - self.log_norm[rows, last]
            total -= float(scores.sum())
            count += following.size
        if not count:
            raise ValueError("no chunk of two or more samples to score")
        return total / count


def momentum_floor(
    chunks: Sequence[np.ndarray],
    alpha: float = 1.0,
    strength: float = 50.0,
    reach: int = MOMENTUM_REACH,
) -> MomentumFloor:
    """The next one-step change given the previous one, fitted on ``chunks`` (all channels).

    Real envelopes move in bursts, so a change predicts the next (docs/method.md section 8):
    this floor is what a generator that reads nothing of its context but the last two values
    achieves, and a model that uses its 150 steps of context must go below it as well as below
    :func:`step_change_floor`. Each bin's histogram is backed off to the change histogram
    (:func:`step_change_log_probs`, add-``alpha`` smoothed) like a Dirichlet prior of weight
    ``strength``: a bin seen ``n`` times weighs its own counts by ``n / (n + strength)``, so a
    rare previous change predicts almost as the plain histogram does.
    """
    if strength <= 0 or reach < 1:
        raise ValueError(f"need strength > 0 and reach >= 1, got {strength} and {reach}")
    width = 2 * VALUE_MAX + 1
    bins = 2 * reach + 1
    counts = np.zeros(bins * width)
    for chunk in chunks:
        d = np.diff(np.asarray(chunk, dtype=np.int64), axis=0)
        previous = np.clip(d[:-1], -reach, reach) + reach
        counts += np.bincount((previous * width + d[1:] + VALUE_MAX).ravel(), minlength=counts.size)
    counts = counts.reshape(bins, width)
    prior = np.exp(step_change_log_probs(chunks, alpha))
    seen = counts.sum(axis=1, keepdims=True)
    probs = np.vstack([(counts + strength * prior) / (seen + strength), prior])
    cumulative = np.concatenate([np.zeros((len(probs), 1)), np.cumsum(probs, axis=1)], axis=1)
    last = np.arange(N_VALUES)  # the changes from u inside 0..999: -u .. 999 - u
    inside = cumulative[:, 2 * VALUE_MAX + 1 - last] - cumulative[:, VALUE_MAX - last]
    return MomentumFloor(np.log(probs), np.log(inside))


def energy_score(real: np.ndarray, samples: np.ndarray, prompt_length: int) -> np.ndarray:
    """Energy score per prompt ``(N,)``, on the generated steps, all channels, values / 999.

    ``real`` is ``(N, T, C)``; ``samples`` is ``(N, m, T, C)`` (``m`` completions of each
    prompt; ``m = 1`` is a point forecast). The second term uses the unbiased pair mean
    ``1 / (m (m - 1)) sum_{i != j}``. Lower is better; the true distribution minimises it.
    """
    real = np.asarray(real, dtype=np.float64)
    samples = np.asarray(samples, dtype=np.float64)
    if real.ndim != 3 or samples.ndim != 4 or samples.shape[:1] + samples.shape[2:] != real.shape:
        raise ValueError(
            f"real must be (N, T, C) and samples (N, m, T, C) alike, got {real.shape} and"
            f" {samples.shape}"
        )
    if not 0 <= prompt_length < real.shape[1]:
        raise ValueError(f"prompt_length {prompt_length} leaves no generated steps")
    r = real[:, prompt_length:].reshape(len(real), -1) / VALUE_MAX
    g = samples[:, :, prompt_length:].reshape(*samples.shape[:2], -1) / VALUE_MAX
    accuracy = np.linalg.norm(g - r[:, None], axis=2).mean(axis=1)
    m = g.shape[1]
    if m == 1:
        return accuracy
    pairs = np.linalg.norm(g[:, :, None] - g[:, None], axis=3).sum(axis=(1, 2)) / (m * (m - 1))
    return accuracy - 0.5 * pairs


def energy_score_real(
    windows: np.ndarray,
    origins: np.ndarray,
    scored: np.ndarray,
    prompt_length: int,
    m: int,
    seed: int,
) -> float | None:
    """The real-vs-real reference: the mean energy score of the ``scored`` windows, each
    completed by up to ``m`` other real ``windows`` of the same context (seeded draw).

    A perfect sampler's expected energy score is half the mean distance between two real
    continuations of the prompt, above 0, so a skill measured against 0 never reaches 1.
    Scoring real continuations as if a generator had made them measures that level from above:
    the windows share the prompt's context, not its state, so a generator that reads the prompt
    can score below this reference (the perfect sampler's own score would need two real
    continuations of one prompt).
    Each prompt's completions are other windows' continuations, shifted per channel so that
    they start from this prompt's last step (the prompt fixes the level; a perfect sampler
    continues from it), clipped to 0..999. A window that shares a sample with the scored one
    (``origins``: chunk and first sample, :func:`~chatemg.protocol.windows.chunk_window_origins`)
    is never drawn: it would contain the answer. Prompts with fewer than two such windows are
    left out; None when none is left.
    """
    windows = np.asarray(windows, dtype=np.int64)
    length = windows.shape[1]
    rng = np.random.default_rng(seed)
    scores = []
    for i in scored:
        chunk, start = origins[i]
        apart = (origins[:, 0] != chunk) | (np.abs(origins[:, 1] - start) >= length)
        others = np.flatnonzero(apart)
        if len(others) < 2:
            continue
        drawn = windows[rng.choice(others, size=min(m, len(others)), replace=False)]
        shift = windows[i, prompt_length - 1] - drawn[:, prompt_length - 1]
        completions = np.repeat(windows[i][None], len(drawn), axis=0)
        continued = drawn[:, prompt_length:] + shift[:, None]
        completions[:, prompt_length:] = np.clip(continued, 0, VALUE_MAX)
        scores.append(energy_score(windows[i][None], completions[None], prompt_length)[0])
    return float(np.mean(scores)) if scores else None


def random_walk(
    windows: np.ndarray,
    prompt_length: int,
    chunks: Sequence[np.ndarray],
    m: int,
    seed: int,
) -> np.ndarray:
    """``m`` random walks per window ``(N, m, T, C)``: the prompt, then real one-step changes.

    Each step adds an 8-channel change row drawn at random from the training chunks (so the
    channels move together as they do in real data) to the previous step, clipped to 0..999.
    """
    windows = np.asarray(windows, dtype=np.int64)
    changes = _changes(chunks)
    n, length = windows.shape[:2]
    steps = length - prompt_length
    rng = np.random.default_rng(seed)
    drawn = changes[rng.integers(0, len(changes), size=(n, m, steps))]  # (N, m, steps, C)
    out = np.repeat(windows[:, None], m, axis=1)
    level = out[:, :, prompt_length - 1]
    for t in range(steps):
        level = np.clip(level + drawn[:, :, t], 0, VALUE_MAX)
        out[:, :, prompt_length + t] = level
    return out


def nearest_continuations(
    windows: np.ndarray,
    prompt_length: int,
    chunks: Sequence[np.ndarray],
    m: int,
    stride: int = 4,
) -> np.ndarray:
    """The ``m`` training windows whose prompts are closest, as samples ``(N, m, T, C)``.

    Training windows are cut from ``chunks`` every ``stride`` samples; each held-out prompt
    keeps its own first ``prompt_length`` steps and takes the real continuations of the ``m``
    training windows nearest to it (Euclidean over the prompt's steps and channels): an analog
    ensemble, the sampler a generator that merely memorised its training data would be.
    """
    windows = np.asarray(windows, dtype=np.int64)
    length = windows.shape[1]
    library = chunk_windows(chunks, length, stride).astype(np.float64)
    if len(library) < m:
        raise ValueError(f"{len(library)} training windows of {length} steps, fewer than m={m}")
    keys = library[:, :prompt_length].reshape(len(library), -1)
    queries = windows[:, :prompt_length].reshape(len(windows), -1).astype(np.float64)
    distances = (queries**2).sum(1)[:, None] - 2 * queries @ keys.T + (keys**2).sum(1)[None]
    nearest = np.argsort(distances, axis=1, kind="stable")[:, :m]  # (N, m)
    out = np.repeat(windows[:, None], m, axis=1)
    out[:, :, prompt_length:] = library[nearest][:, :, prompt_length:].astype(np.int64)
    return out


def continuation_scores(
    real: np.ndarray,
    samples: np.ndarray,
    prompt_length: int,
    train_chunks: Sequence[np.ndarray],
    seed: int,
) -> dict[str, float]:
    """A generator's ``samples`` ``(N, m, T, C)`` of ``real`` windows, beside the baselines.

    Means over prompts of the energy score of the samples, of persistence, of ``m`` random
    walks and of the ``m`` nearest training continuations (the last two from
    ``train_chunks``, the generator's training data), and the NRMSE of the first sample and
    of persistence (the paper's number: it cannot rank a sampler above a point forecast near
    the conditional mean, see the module doc).
    """
    m = samples.shape[1]
    persistence = persistence_forecast(real, prompt_length)
    return {
        "energy_score": float(energy_score(real, samples, prompt_length).mean()),
        "energy_score_persistence": float(
            energy_score(real, persistence[:, None], prompt_length).mean()
        ),
        "energy_score_random_walk": float(
            energy_score(
                real, random_walk(real, prompt_length, train_chunks, m, seed), prompt_length
            ).mean()
        ),
        "energy_score_nearest": float(
            energy_score(
                real, nearest_continuations(real, prompt_length, train_chunks, m), prompt_length
            ).mean()
        ),
        "nrmse": float(nrmse(real, samples[:, 0], prompt_length).mean()),
        "nrmse_persistence": float(nrmse(real, persistence, prompt_length).mean()),
    }
