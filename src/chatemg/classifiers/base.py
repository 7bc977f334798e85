"""The one interface every intent classifier of the benchmark sits behind.

A classifier maps windows ``(N, L, 8)`` of envelope integers ``0..999`` to intents
``0 relax, 1 open, 2 close``. The three methods of the paper use it in three ways:

- *Self* and *ChatEMG*: :meth:`IntentClassifier.fit` from scratch on the support set (plus, for
  ChatEMG, the synthetic windows);
- *Fine-tune*: :meth:`IntentClassifier.pretrain` on the windows of all the generators' training
  recordings, then :meth:`IntentClassifier.adapt` on the new recording's support windows. What
  "adapt" means differs per classifier (LDA and random forests have no gradient fine-tuning);
  each subclass documents its definition and why.

``pretrain`` takes each window's pre-training recording (``groups``) besides its intent, for a
classifier whose adaptation treats the recordings apart (LDA centres each one on its own class
means); the others ignore it. ``adapt`` always starts from the pre-trained state, never from
an earlier adaptation, so one ``pretrain`` serves every recording of a fold. ``fit`` discards
any pre-training.

Public methods validate their inputs here (one clear ``ValueError`` per problem) and hand
subclasses clean arrays: windows as given (any integer or float dtype, values in ``0..999``)
and labels as ``int64``. Classifiers rescale to ``[-1, 1]`` themselves (:func:`scale_to_unit`).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Self

import numpy as np

from chatemg.intents import INTENTS
from chatemg.recording import N_CHANNELS, VALUE_MAX

#: The intent codes a classifier predicts, in the column order of ``predict_proba``.
CLASSES = np.array([int(i) for i in INTENTS], dtype=np.int64)
N_CLASSES = len(CLASSES)


def scale_to_unit(x: np.ndarray) -> np.ndarray:
    """Envelope values ``0..999`` to ``[-1, 1]`` as ``float32``: ``x / 999 * 2 - 1``."""
    return np.asarray(x, dtype=np.float32) / np.float32(VALUE_MAX) * np.float32(2) - np.float32(1)


def flatten_scaled(x: np.ndarray) -> np.ndarray:
    """Windows ``(N, L, 8)`` to scaled row vectors ``(N, L * 8)`` (time-major, as reshape)."""
    return scale_to_unit(x).reshape(len(x), -1)


def check_windows(x: np.ndarray, what: str = "windows") -> np.ndarray:
    """Windows must be a non-empty real ``(N, L, 8)`` array with values in ``0..999``."""
    x = np.asarray(x)
    if x.ndim != 3 or x.shape[2] != N_CHANNELS:
        raise ValueError(f"{what} must be shaped (N, L, {N_CHANNELS}), got {x.shape}")
    if x.shape[0] == 0 or x.shape[1] == 0:
        raise ValueError(
            f"{what} must hold at least one window of at least one step, got {x.shape}"
        )
    if not (np.issubdtype(x.dtype, np.integer) or np.issubdtype(x.dtype, np.floating)):
        raise ValueError(f"{what} must hold envelope numbers 0..{VALUE_MAX}, got dtype {x.dtype}")
    low, high = x.min(), x.max()
    if not (np.isfinite(low) and np.isfinite(high)) or low < 0 or high > VALUE_MAX:
        raise ValueError(
            f"{what} values must lie in 0..{VALUE_MAX} (unscaled envelope), got {low}..{high}"
        )
    return x


def check_labels(y: np.ndarray, n: int, what: str = "labels") -> np.ndarray:
    """Labels must be ``(n,)`` integers among the intent codes ``0, 1, 2``; returns int64."""
    y = np.asarray(y)
    if y.ndim != 1 or y.shape[0] != n:
        raise ValueError(f"{what} must be shaped ({n},) to match the windows, got {y.shape}")
    if not np.issubdtype(y.dtype, np.integer):
        raise ValueError(f"{what} must be integer intent codes, got dtype {y.dtype}")
    bad = np.setdiff1d(np.unique(y), CLASSES)
    if bad.size:
        raise ValueError(
            f"{what} must be intent codes {CLASSES.tolist()} (relax, open, close),"
            f" got {bad.tolist()}"
        )
    return y.astype(np.int64)


def expand_proba(proba: np.ndarray, classes: np.ndarray) -> np.ndarray:
    """Probabilities over a model's ``classes`` to columns over all of :data:`CLASSES`."""
    full = np.zeros((proba.shape[0], N_CLASSES), dtype=np.float64)
    full[:, np.searchsorted(CLASSES, classes)] = proba
    return full


class IntentClassifier(ABC):
    """A window classifier with *Self*-style ``fit`` and *Fine-tune*-style ``pretrain``/``adapt``.

    Subclasses set ``seed`` (an ``int``; same data and seed give identical predictions on CPU)
    and implement ``_fit``, ``_pretrain``, ``_adapt`` and ``_predict_proba`` on validated input;
    ``_pretrain`` gets ``groups`` as an ``(N,)`` array (all zeros when none were given).
    """

    seed: int

    def __post_init__(self) -> None:
        self.window_length_: int | None = None  # L of the windows the model was trained on
        self.pretrained_length_: int | None = None  # L of the pre-training windows

    # ---- the public interface -------------------------------------------------------------
    def fit(self, x: np.ndarray, y: np.ndarray) -> Self:
        """Train from scratch on windows ``x`` (N, L, 8) and intents ``y`` (N,)."""
        x, y = self._training_set(x, y, "training")
        self.pretrained_length_ = None
        self._fit(x, y)
        self.window_length_ = x.shape[1]
        return self

    def pretrain(self, x: np.ndarray, y: np.ndarray, groups: np.ndarray | None = None) -> Self:
        """Train from scratch on the pre-training windows; the model then predicts as is.

        ``groups`` (N,) names each window's recording (any hashable labels; ``None``: one
        recording), so that adaptation can tell between-recording shifts from within-class
        spread.
        """
        x, y = self._training_set(x, y, "pre-training")
        if groups is None:
            groups = np.zeros(len(y), dtype=np.int64)
        groups = np.asarray(groups)
        if groups.shape != y.shape:
            raise ValueError(
                f"pre-training groups must be shaped ({len(y)},) to match the windows,"
                f" got {groups.shape}"
            )
        self._pretrain(x, y, groups)
        self.window_length_ = self.pretrained_length_ = x.shape[1]
        return self

    def adapt(self, x: np.ndarray, y: np.ndarray) -> Self:
        """Adapt the pre-trained model to support windows (always from the pre-trained state)."""
        if self.pretrained_length_ is None:
            raise RuntimeError(f"{type(self).__name__}.adapt() needs pretrain() first")
        x = check_windows(x, "support windows")
        y = check_labels(y, x.shape[0], "support labels")
        if x.shape[1] != self.pretrained_length_:
            raise ValueError(
                f"support windows have {x.shape[1]} steps, the pre-training windows"
                f" {self.pretrained_length_}"
            )
        self._adapt(x, y)
        self.window_length_ = x.shape[1]
        return self

    def predict_proba(self, x: np.ndarray) -> np.ndarray:
        """Class probabilities ``(N, 3)``, columns in intent order (relax, open, close)."""
        return self._predict_proba(self._query(x))

    def predict(self, x: np.ndarray) -> np.ndarray:
        """Intents ``(N,)`` as ``int64`` codes."""
        return CLASSES[np.argmax(self.predict_proba(x), axis=1)]

    # ---- what subclasses implement ----------------------------------------------------------
    @abstractmethod
    def _fit(self, x: np.ndarray, y: np.ndarray) -> None: ...

    @abstractmethod
    def _pretrain(self, x: np.ndarray, y: np.ndarray, groups: np.ndarray) -> None: ...

    @abstractmethod
    def _adapt(self, x: np.ndarray, y: np.ndarray) -> None: ...

    @abstractmethod
    def _predict_proba(self, x: np.ndarray) -> np.ndarray: ...

    # ---- validation ---------------------------------------------------------------------------
    def _training_set(self, x: np.ndarray, y: np.ndarray, what: str) -> tuple[np.ndarray, ...]:
        x = check_windows(x, f"{what} windows")
        y = check_labels(y, x.shape[0], f"{what} labels")
        if np.unique(y).size < 2:
            raise ValueError(f"{what} labels must hold at least two intents, got {np.unique(y)}")
        return x, y

    def _query(self, x: np.ndarray) -> np.ndarray:
        if self.window_length_ is None:
            raise RuntimeError(f"{type(self).__name__}.predict() before fit() or pretrain()")
        x = check_windows(x)
        if x.shape[1] != self.window_length_:
            raise ValueError(
                f"windows have {x.shape[1]} steps, the classifier was trained on"
                f" {self.window_length_}"
            )
        return x
