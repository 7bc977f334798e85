"""Trivial generators: the bars ChatEMG must clear downstream, not only in its scores.

Each keeps a window's first ``prompt_length`` steps and never reads past them
(``reads_continuation = False``), as ChatEMG does; after the prompt each puts the simplest
continuation a reader can name, the baselines of the energy score (docs/method.md section 8):

- :class:`Persistence` holds each channel's last prompt value: near the conditional mean
  while an intent is held, with no spread at all. It learns nothing.
- :class:`RandomWalk` adds real one-step changes of its training pool to the last prompt
  value: real step sizes and channels that move together, but no memory (each change is
  drawn anew, where a real one is correlated with the one before).
- :class:`Nearest` takes the real continuation of a training-pool window whose prompt is
  closest: real bursts and plateaus, someone else's.

The last two sample with :func:`chatemg.generators.scoring.scores.random_walk` and
:func:`~chatemg.generators.scoring.scores.nearest_continuations`, the functions that score every
generator's energy beside these baselines, so a generator's downstream row and the energy
baseline of the same name describe one sampler (the nearest baseline takes the ``m`` nearest
continuations in order, the generator draws each from the ``k`` nearest). Their fitted
state is the pool itself (the chunks they were fitted on, kept by the reuse store as one
``.npz``): the walk draws its changes from it, the nearest neighbour cuts its library from it
at the window length asked.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from chatemg.generators.interface import (
    TrainedGenerator,
    UntrainedGenerator,
    check_windows,
    require_chunks,
)
from chatemg.generators.scoring.scores import (
    nearest_continuations,
    persistence_forecast,
    random_walk,
    step_change_floor,
)

POOL = "pool.npz"


class Persistence(UntrainedGenerator):
    """Each channel's last prompt value, held for every generated step."""

    def complete(self, windows: np.ndarray, prompt_length: int, seed: int) -> np.ndarray:
        x = check_windows(windows, prompt_length)
        return persistence_forecast(x, prompt_length).astype(np.int16)


class _PoolGenerator(TrainedGenerator):
    """A generator whose fitted state is its training chunks (see module doc)."""

    def __post_init__(self) -> None:
        self.pool: list[np.ndarray] | None = None

    def settings(self) -> dict[str, Any]:
        """Nothing but the chunks determines the fitted state."""
        return {}

    def fit(
        self,
        chunks: Sequence[np.ndarray],
        seed: int,
        logger: Any = False,
        checkpoint_dir: Path | None = None,
    ) -> None:
        require_chunks(self, chunks)
        self.pool = [np.asarray(c, dtype=np.int16) for c in chunks]

    def fitted_pool(self) -> list[np.ndarray]:
        """The chunks :meth:`fit` kept (or :meth:`load` read back)."""
        if self.pool is None:
            raise RuntimeError(f"{type(self).__name__} used before fit() or load()")
        return self.pool

    def save(self, directory: Path) -> None:
        pool = self.fitted_pool()
        lengths = np.array([len(c) for c in pool], dtype=np.int64)
        np.savez_compressed(directory / POOL, values=np.concatenate(pool), lengths=lengths)

    def load(self, directory: Path) -> None:
        with np.load(directory / POOL, allow_pickle=False) as saved:
            values, lengths = saved["values"], saved["lengths"]
        if values.ndim != 2 or lengths.sum() != len(values):
            raise ValueError(f"{directory / POOL}: chunk lengths do not add up to its values")
        self.pool = np.split(values, np.cumsum(lengths)[:-1])


@dataclass
class RandomWalk(_PoolGenerator):
    """The last prompt value plus real one-step changes of the pool, clipped to 0..999.

    Each generated step adds one 8-channel change row drawn at random from the pool (channels
    move together, as in real data); every completion draws its own sequence.
    """

    def complete(self, windows: np.ndarray, prompt_length: int, seed: int) -> np.ndarray:
        x = check_windows(windows, prompt_length)
        walks = random_walk(x, prompt_length, self.fitted_pool(), 1, seed)
        return walks[:, 0].astype(np.int16)

    def nll(self, windows: np.ndarray) -> float:
        """The step-change floor's cross-entropy, fitted on the pool (docs/method.md section 8).

        That floor, "last value + the pool's one-step-change histogram", is the walk's own
        next-value distribution made finite and per value: add-one smoothing (the walk never
        draws a change the pool lacks, so its literal NLL of a held-out window is infinite),
        channels pooled (the walk draws channel c's change from channel c of a drawn row) and
        renormalised at 0 and 999 where the walk clips. So a table shows the walk at the floor
        (``nll`` = ``nll_floor``): the bar it defines, not a skill.
        """
        return step_change_floor(self.fitted_pool()).nll(windows)


@dataclass
class Nearest(_PoolGenerator):
    """The real continuation of one of the ``k`` pool windows whose prompts are closest.

    The library is every window of the query's length cut from the pool every ``stride``
    samples; closeness is Euclidean over all prompt steps and channels. Each completion is
    drawn uniformly from the prompt's ``k`` nearest (with replacement), not taken in order:
    :meth:`complete` sees the completions of one prompt only as repeated rows and must give
    what :meth:`complete_grouped` gives, and one prompt then still gets ``k`` different real
    continuations (``k`` = 8, the completions the energy score's nearest baseline takes).

    The continuation is not shifted to the prompt's last level: the whole prompt already picks
    a neighbour at the patient's level, and a shift would write values the pool never had
    (and clip them at 0 and 999), where this baseline's point is a real recorded signal. What
    is left is a jump at the prompt boundary of the neighbour's last prompt step against the
    patient's.
    """

    k: int = 8
    stride: int = 4

    def sampling_settings(self) -> dict[str, Any]:
        return {"k": self.k, "stride": self.stride}

    def complete(self, windows: np.ndarray, prompt_length: int, seed: int) -> np.ndarray:
        x = check_windows(windows, prompt_length)
        _, first, inverse = np.unique(
            x[:, :prompt_length], axis=0, return_index=True, return_inverse=True
        )  # each distinct prompt searched once, however often it is repeated
        candidates = nearest_continuations(
            x[first], prompt_length, self.fitted_pool(), self.k, self.stride
        )
        pick = np.random.default_rng(seed).integers(0, self.k, size=len(x))
        return candidates[inverse.reshape(-1), pick].astype(np.int16)
