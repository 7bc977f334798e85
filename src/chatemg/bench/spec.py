"""What a benchmark cell and its methods share: the cell's settings, a scored recording, and
what a method hands back.

A leaf of :mod:`chatemg.bench`: the cell (:mod:`chatemg.bench.cell`) runs a method and the
methods (:mod:`chatemg.bench.methods`) train classifiers, and neither imports the other; both
read these types. A method is a :class:`TrainingMethod` subclass that *returns* what it
computed (:class:`Prepared` before the first recording, :class:`Trained` per recording, the
discriminative scores at the end), and :func:`~chatemg.bench.cell.run_cell` merges it into the
cell's result, so no method writes into a result it does not own.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any, ClassVar

import numpy as np

from chatemg.classifiers import IntentClassifier
from chatemg.errors import ConfigError
from chatemg.generators import IntentGenerator, TrainResult
from chatemg.paper import N_SYNTHETIC, PROMPT_LENGTH
from chatemg.protocol.scenarios import Fold
from chatemg.protocol.splits import SupportQuery
from chatemg.protocol.windows import Windows, WindowSpec
from chatemg.recording import Recording, RecordingSet
from chatemg.session.controller import DIRECT, Controller
from chatemg.synthesis import DiscriminativeQuality, Quality, check_n_synthetic
from chatemg.zoo import GeneratorStore, RemoteModels


class QueryMode(StrEnum):
    """Where a recording's classifier is scored.

    ``same_recording`` (the paper): the motions after the support motion. ``later_recordings``:
    the later intent-inferral recordings of the same subject and session in the fold - a
    classifier trained at the start of a session and used afterwards; the session's last
    recording then has no query and is not scored. ``oracle_split``: the motions after the
    support motion cut in two (:func:`~chatemg.protocol.splits.oracle_split`); every method is
    scored on the later part, and the earlier part is held out as the oracle method's real
    windows (:class:`~chatemg.bench.methods.OracleMethod`) and TSTR's real reference; a
    recording with one query motion then has nothing to cut and is not scored.
    ``later_oracle``: the oracle split of a new session (a dataset whose recordings hold one
    query motion each, as CIIL's): of the later recordings, the first is held out for the
    oracle and TSTR's real reference and never scored, and every method is scored on the
    rest; a recording with fewer than two later ones is not scored.
    """

    SAME_RECORDING = "same_recording"
    LATER_RECORDINGS = "later_recordings"
    ORACLE_SPLIT = "oracle_split"
    LATER_ORACLE = "later_oracle"

    @property
    def holds_out(self) -> bool:
        """Whether the mode holds real windows of the new context out for the oracle."""
        return self in (QueryMode.ORACLE_SPLIT, QueryMode.LATER_ORACLE)


@dataclass(frozen=True)
class CellSpec:
    """What one cell runs, besides the data and the model factories: its method (a
    :class:`TrainingMethod` subclass, which ``conf/method/<name>.yaml`` names) and settings."""

    method: type[TrainingMethod]
    window: WindowSpec = WindowSpec()
    prompt_length: int = PROMPT_LENGTH
    n_synthetic: int = N_SYNTHETIC
    pretrain_stride: int = 32
    nrmse_windows: int = 100
    nrmse_recordings: int = 3
    quality_samples: int = 8  # completions per quality prompt (the energy score needs >= 2)
    seed: int = 0
    support_seconds: float | None = None
    query: QueryMode = QueryMode.SAME_RECORDING
    stream_every: int = 4  # the query's replay through the orthosis rule predicts every N steps
    controller: Controller = DIRECT  # between the replay's classifier and the orthosis

    def __post_init__(self) -> None:
        if self.stream_every < 1:
            raise ConfigError(f"stream_every must be >= 1, got {self.stream_every}")
        if self.support_seconds is not None and self.support_seconds <= 0:
            raise ConfigError(f"support_seconds must be > 0, got {self.support_seconds}")
        if self.quality_samples < 1:
            raise ConfigError(f"quality_samples must be >= 1, got {self.quality_samples}")
        check_n_synthetic(self.n_synthetic)
        if not 0 < self.prompt_length < self.window.length:
            raise ConfigError(
                f"prompt_length ({self.prompt_length}) must lie between 0 and window.length"
                f" ({self.window.length}), exclusive"
            )


@dataclass(frozen=True)
class ScoredRecording:
    """One intent-inferral recording the cell scores, at ``index`` in the cell's order."""

    index: int
    fold: Fold
    recording: Recording
    split: SupportQuery
    query: Windows
    pure: np.ndarray
    seed: int  # of its sampling: fixed by its place in the folds, whatever order it is made in
    scores_generators: bool  # among the first ``nrmse_recordings``: generator quality too
    extra: Windows | None = None  # the oracle split's held-out real windows (single-intent)
    #: the stretches the query windows were cut from, each replayed as a stream for what a
    #: patient feels: (recording, (start, stop)); empty where one is not a continuous capture
    streams: tuple[tuple[Recording, tuple[int, int]], ...] = ()


@dataclass(frozen=True)
class GeneratorSide:
    """How the synthetic method gets its generators.

    ``make`` builds one untrained generator; ``store`` keeps trained models and their windows
    for reuse; ``config`` (the generator's config, e.g. Hydra's) is stored with each trained
    generator, so that ``chatemg-adapt`` can rebuild it from the store alone; ``remote`` (the
    tracking server's registry) serves generators the store lacks and receives those trained;
    ``logger`` gives a Lightning logger for a metric prefix (the training curves).
    """

    make: Callable[[], IntentGenerator]
    store: GeneratorStore | None = None
    config: Mapping[str, Any] | None = None
    remote: RemoteModels | None = None
    logger: Callable[[str], Any] | None = None


@dataclass(frozen=True)
class Cell:
    """What a method reads: the cell's data, spec and factories."""

    recordings: RecordingSet
    folds: Sequence[Fold]
    spec: CellSpec
    make_classifier: Callable[[], IntentClassifier]
    generators: GeneratorSide | None = None


@dataclass(frozen=True)
class Prepared:
    """What a method learnt of its generators before the first classifier (none but the
    synthetic method's have any): each fold's content keys by intent, how many models were
    reused and trained, and each newly seen training curve by ``"<fold> <intent>"``."""

    generator_keys: Mapping[str, Mapping[str, str]] = field(default_factory=dict)
    generators_reused: int = 0
    generators_trained: int = 0
    curves: Mapping[str, TrainResult] = field(default_factory=dict)


@dataclass(frozen=True)
class Trained:
    """A recording's classifier and the number of synthetic windows among what it learnt;
    ``controls`` are further classifiers the cell scores on the same query windows, by the
    result column their accuracy goes to (the synthetic method's ``tstr`` and ``trtr``);
    ``quality`` the generators' scores on this recording by intent label, and ``example``
    (recording id, real, query and synthetic windows) what the cell's sample figure shows."""

    classifier: IntentClassifier
    n_synthetic: int = 0
    controls: Mapping[str, IntentClassifier] = field(default_factory=dict)
    quality: Mapping[str, Quality] = field(default_factory=dict)
    example: tuple[str, Windows, Windows, Windows] | None = None


class TrainingMethod(ABC):
    """One cell's way of training each recording's classifier (one object per cell).

    A method is this class and its config (``conf/method/<name>.yaml``: its ``class`` names
    the subclass, ``takes_generator`` pairs it with every generator, ``label`` and ``order``
    are what reports show): nothing else lists it.
    """

    #: Whether the classifier or the generators learn from the fold's pool (its recordings
    #: are then the run's training dataset).
    reads_pool: ClassVar[bool] = False

    def __init__(self, cell: Cell) -> None:
        self.cell = cell

    def prepare(self, scored: Sequence[ScoredRecording]) -> Prepared:
        """What the method makes before the first recording's classifier (default: nothing);
        ``scored`` are the recordings the cell will ask :meth:`train` for, in order."""
        return Prepared()

    @abstractmethod
    def train(self, item: ScoredRecording) -> Trained:
        """The classifier of one recording, trained by this method (never on its query)."""

    def finish(self) -> dict[str, DiscriminativeQuality]:
        """What the method scores once every recording is trained, by intent label (default:
        nothing)."""
        return {}
