"""A seeded simulator of the authors' protocol: chatemg's embedded default dataset.

It lets the whole benchmark run on a fresh machine with no download. It is not a model of
stroke EMG; it reproduces the *structure* that makes intent inferral hard in the paper's data,
so that classifiers land well below ceiling and the adaptation scenarios have something to
adapt to. Every number below is a :class:`SimulatorConfig` field.

Protocol (as in the paper, ``docs/method.md`` section 2). One recording is one continuous 100 Hz
capture: relax (``initial_relax_s``), then ``motions_per_recording`` times open (``cue_s``),
relax (``relax_s``), close (``cue_s``), relax - about 61 s for three motions. Durations are
jittered so that motions never line up sample for sample across recordings. Labels follow the
*cue*, as the authors' ``gt`` column does.

Signal model, for 8 electrodes evenly spaced around the forearm (electrode ``c`` at angle
``2 pi c / 8``). The envelope of channel ``c`` at time ``t`` is::

    x = roll(rest + tone + scale_open a_open(t) P_open + scale_close a_close(t) P_close)
        * gain * drift(t) * exp(z(t) - sigma^2 / 2) * (1 + noise_cv eps)

- ``P_open`` / ``P_close`` (per subject): a von Mises bump over electrode angle, centred near
  the extensors (``open_centre``) or the flexors (``close_centre``), with a subject-specific
  centre and width (``pattern_kappa``), times a per-electrode log-normal texture
  (``texture_sigma``: real patterns are not smooth), plus ``co_contraction`` times the
  antagonist's bump - people stiffen the whole hand, which is what pulls open and close towards
  each other in real data. Each pattern is scaled so that its strongest channel sits at a
  subject-specific peak (``open_level`` / ``close_level``), well below the 999 ceiling.
- ``rest`` (per subject and electrode, uniform in ``rest_level``): the resting tone and
  electrode noise floor.
- ``a_k(t)``: muscle activation for intent ``k``. It follows the cue only after a reaction
  time (uniform in ``reaction_time_s``, drawn afresh at every cue onset and release) and then
  moves towards a per-cue effort (log-normal, ``effort_sigma``) with first-order dynamics
  (``onset_tau_s`` rising, ``offset_tau_s`` falling). Because the labels follow the cue, the
  windows that end just after a transition carry the new label over the old activity: the hard
  windows of real data.
- ``z(t)``: Ornstein-Uhlenbeck (AR(1)) fluctuation of log amplitude with time constant
  ``fluctuation_tau_s`` and standard deviation ``fluctuation_sigma``; a share
  ``fluctuation_shared`` is common to all channels (overall effort wavers), the rest is per
  channel (motor units recruit unevenly). ``eps`` is white noise whose size grows with the
  signal (``noise_cv``), as an envelope's does.
- Session (one donning): electrodes land rotated - the first session is the reference (roll 0),
  every later session rolls the ring by ``+-session_roll`` electrodes per subject - and each
  electrode's contact gain changes (log-normal, ``session_gain_sigma``). A smaller
  per-recording gain (``recording_gain_sigma``) and a slow log-linear drift over the recording
  (``drift_sigma``: sweat, fatigue) make the query motions differ from the support motion.
- Condition (a use context inside a session, e.g. "B" = arm lifted off the table): a condition
  named in ``condition_effects`` as ``(name, tone, intent_scale)`` adds a baseline ``tone``
  (holding the arm up: a von Mises bump of that peak at a subject-specific angle, width
  ``condition_tone_kappa``) and rescales the intent patterns by ``intent_scale``, varied per
  subject and intent (``condition_scale_sigma``). Conditions not named there are the reference.

The result is rounded and clipped to integers in ``0..999`` (int16), then passed through
``filtering`` (the paper's median filter of 9).

Determinism: every random ingredient draws from its own ``np.random.SeedSequence(seed,
spawn_key=(kind, indices...))`` - a subject's patterns from ``(SUBJECT, subject)``, a donning
from ``(SESSION, subject, session)``, a use context from ``(CONDITION, subject, condition)`` and
a recording's timeline and noise from ``(RECORDING, subject, session, condition, recording)``.
The same config gives bit-identical arrays, and adding subjects, sessions, conditions or
recordings leaves the existing ones unchanged.
"""

from __future__ import annotations

from collections.abc import Collection
from dataclasses import asdict, dataclass, fields
from enum import IntEnum
from pathlib import Path
from typing import Any

import numpy as np
from scipy import signal

from chatemg.data.envelope import MedianFilter
from chatemg.data.motions import find_motions
from chatemg.errors import ChatEMGError
from chatemg.intents import Intent
from chatemg.recording import (
    N_CHANNELS,
    SAMPLE_RATE_HZ,
    VALUE_MAX,
    Recording,
    RecordingSet,
    Segment,
)

DATASET = "simulated"
SIMULATOR = "chatemg.simulated"

Range = tuple[float, float]

_ANGLES = 2 * np.pi * np.arange(N_CHANNELS) / N_CHANNELS
_ACTIVE = (Intent.OPEN, Intent.CLOSE)


class _Key(IntEnum):
    """First word of every spawn key, so that the ingredients' streams never coincide."""

    SUBJECT = 0
    SESSION = 1
    CONDITION = 2
    RECORDING = 3


@dataclass(frozen=True)
class SimulatorConfig:
    """Every parameter of the simulator (see the module doc for what each one models).

    Times are in seconds; levels in envelope units (0..999); electrode positions in electrodes
    (0..8 around the ring); a ``Range`` is a ``(low, high)`` uniform draw. ``condition_effects``
    entries are ``(condition, tone peak, intent scale)``; entries for conditions that are not
    simulated are ignored, so a config may select ``conditions=("A",)`` alone.
    """

    seed: int = 0
    n_subjects: int = 5
    sessions: tuple[str, ...] = ("1", "2")
    conditions: tuple[str, ...] = ("A", "B")
    recordings_per_condition: int = 3
    motions_per_recording: int = 3
    # protocol timing
    initial_relax_s: Range = (4.0, 5.0)
    cue_s: float = 5.0
    cue_jitter_s: float = 0.25
    relax_s: Range = (4.0, 5.0)
    # subject physiology
    rest_level: Range = (10.0, 30.0)
    open_level: Range = (120.0, 380.0)
    close_level: Range = (150.0, 420.0)
    open_centre: float = 2.0
    close_centre: float = 6.0
    centre_sigma: float = 0.75
    pattern_kappa: Range = (1.0, 3.0)
    texture_sigma: float = 0.3
    co_contraction: Range = (0.2, 0.55)
    # dynamics of one movement
    reaction_time_s: Range = (0.2, 0.5)
    onset_tau_s: float = 0.15
    offset_tau_s: float = 0.2
    effort_sigma: float = 0.25
    fluctuation_tau_s: float = 0.3
    fluctuation_sigma: float = 0.2
    fluctuation_shared: float = 0.5
    noise_cv: float = 0.15
    # donning, recording and use context
    session_roll: int = 1
    session_gain_sigma: float = 0.15
    recording_gain_sigma: float = 0.05
    drift_sigma: float = 0.1
    condition_effects: tuple[tuple[str, float, float], ...] = (("B", 40.0, 0.8),)
    condition_tone_kappa: float = 2.0
    condition_scale_sigma: float = 0.1

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, list | tuple):
                object.__setattr__(self, f.name, _as_tuple(f.name, value))
        self._validate()

    def _validate(self) -> None:
        """Reject configs that would silently simulate something else than asked."""
        if min(self.n_subjects, self.recordings_per_condition, self.motions_per_recording) < 1:
            raise ValueError("n_subjects, recordings_per_condition, motions_per_recording >= 1")
        for name in ("sessions", "conditions"):
            values = getattr(self, name)
            if not values or len(set(values)) != len(values):
                raise ValueError(f"{name} must be non-empty and unique, got {values}")
        names = [name for name, *_ in self.condition_effects]
        if len(set(names)) != len(names) or any(len(e) != 3 for e in self.condition_effects):
            raise ValueError("condition_effects: one (condition, tone, intent_scale) per condition")
        if any(tone < 0 or scale <= 0 for _, tone, scale in self.condition_effects):
            raise ValueError("condition_effects need tone >= 0 and intent_scale > 0")
        for f in fields(self):
            value = getattr(self, f.name)
            if f.type in ("Range", Range) and not (len(value) == 2 and 0 <= value[0] <= value[1]):
                raise ValueError(f"{f.name} must be (low, high) with 0 <= low <= high")
        if min(self.onset_tau_s, self.offset_tau_s, self.fluctuation_tau_s, self.cue_s) <= 0:
            raise ValueError("time constants and cue_s must be positive")
        if self.cue_jitter_s >= self.cue_s or not 0 <= self.fluctuation_shared <= 1:
            raise ValueError("need cue_jitter_s < cue_s and 0 <= fluctuation_shared <= 1")
        if self.seed < 0 or self.session_roll < 0:
            raise ValueError("seed and session_roll must be >= 0")

    def params(self) -> dict[str, Any]:
        return asdict(self)


def _as_tuple(name: str, value: list[Any] | tuple[Any, ...]) -> tuple[Any, ...]:
    """Config files give lists (and numbers for names); keep hashable tuples, names as str."""
    if name in ("sessions", "conditions"):
        return tuple(str(v) for v in value)
    if name == "condition_effects":
        return tuple((str(e[0]), *e[1:]) for e in value)
    return tuple(value)


@dataclass(frozen=True)
class _Subject:
    """What stays with a person: resting tone and the physical open/close patterns."""

    rest: np.ndarray  # (8,)
    patterns: np.ndarray  # (2, 8): open, close


@dataclass(frozen=True)
class _Session:
    """What one donning changes: electrode rotation and per-electrode contact gain."""

    roll: int
    gain: np.ndarray  # (8,)


@dataclass(frozen=True)
class _Condition:
    """What one use context changes: extra baseline tone and intent amplitude."""

    tone: np.ndarray  # (8,), physical positions
    scale: np.ndarray  # (2,): open, close


def _rng(config: SimulatorConfig, kind: _Key, *indices: int) -> np.random.Generator:
    """The generator of one ingredient, independent of every other ingredient's."""
    return np.random.default_rng(np.random.SeedSequence(config.seed, spawn_key=(kind, *indices)))


def _bump(centre: float, kappa: float) -> np.ndarray:
    """Von Mises bump over electrode angle, 1 at ``centre`` (in electrodes)."""
    return np.exp(kappa * (np.cos(_ANGLES - 2 * np.pi * centre / N_CHANNELS) - 1))


def _subject(config: SimulatorConfig, s: int) -> _Subject:
    """Draw a subject's rest levels and co-contracting open/close patterns."""
    rng = _rng(config, _Key.SUBJECT, s)
    rest = rng.uniform(*config.rest_level, N_CHANNELS)
    nominal = np.array([config.open_centre, config.close_centre])
    centres = nominal + rng.normal(0, config.centre_sigma, 2)
    bumps = np.stack([_bump(c, rng.uniform(*config.pattern_kappa)) for c in centres])
    co = rng.uniform(*config.co_contraction, 2)
    peaks = np.array([rng.uniform(*config.open_level), rng.uniform(*config.close_level)])
    texture = rng.lognormal(0, config.texture_sigma, (2, N_CHANNELS))
    shapes = texture * (bumps + co[:, None] * bumps[::-1])
    patterns = peaks[:, None] * shapes / shapes.max(axis=1, keepdims=True)
    return _Subject(rest=rest, patterns=patterns)


def _session(config: SimulatorConfig, s: int, i: int) -> _Session:
    """Draw a donning: roll 0 for the first session, ``+-session_roll`` for later ones."""
    rng = _rng(config, _Key.SESSION, s, i)
    sign = rng.choice((-1, 1))
    gain = rng.lognormal(0, config.session_gain_sigma, N_CHANNELS)
    return _Session(roll=int(sign * config.session_roll) if i else 0, gain=gain)


def _condition(config: SimulatorConfig, s: int, j: int) -> _Condition:
    """Draw how a subject's signals change in use context ``j`` (same in every session)."""
    rng = _rng(config, _Key.CONDITION, s, j)
    effects = {name: (tone, scale) for name, tone, scale in config.condition_effects}
    if config.conditions[j] not in effects:
        return _Condition(tone=np.zeros(N_CHANNELS), scale=np.ones(2))
    tone, scale = effects[config.conditions[j]]
    centre = rng.uniform(0, N_CHANNELS)
    return _Condition(
        tone=tone * _bump(centre, config.condition_tone_kappa),
        scale=scale * rng.lognormal(0, config.condition_scale_sigma, 2),
    )


def _timeline(config: SimulatorConfig, rng: np.random.Generator) -> np.ndarray:
    """Per-sample cue labels: relax, then open/relax/close/relax per motion, jittered."""
    parts = [(Intent.RELAX, rng.uniform(*config.initial_relax_s))]
    for _ in range(config.motions_per_recording):
        for intent in _ACTIVE:
            jitter = rng.uniform(-config.cue_jitter_s, config.cue_jitter_s)
            parts += [(intent, config.cue_s + jitter), (Intent.RELAX, rng.uniform(*config.relax_s))]
    lengths = [round(seconds * SAMPLE_RATE_HZ) for _, seconds in parts]
    return np.repeat(np.array([int(i) for i, _ in parts], dtype=np.int8), lengths)


def _toward(level: float, target: float, n: int, tau_s: float) -> np.ndarray:
    """``n`` samples of a first-order system starting at ``level`` and moving to ``target``."""
    steps = np.arange(1, n + 1) / SAMPLE_RATE_HZ
    return target + (level - target) * np.exp(-steps / tau_s)


def _activation(
    config: SimulatorConfig, labels: np.ndarray, intent: Intent, rng: np.random.Generator
) -> np.ndarray:
    """Activation of one intent's muscles: lagged, ramped, per-cue effort (see module doc).

    Each cue becomes a drive pulse shifted by a reaction time at onset and at release; the
    activation rises to the pulse's effort with ``onset_tau_s`` and falls back to 0 with
    ``offset_tau_s``. Pulses of one intent are seconds apart, so solving the first-order
    system piece by piece is exact and needs no per-sample loop.
    """
    n = labels.size
    pulses = [
        (
            _react(config, a, n, rng),
            _react(config, b, n, rng),
            rng.lognormal(0, config.effort_sigma),
        )
        for a, b in _cue_intervals(labels, intent)
    ]
    pieces, level = [np.zeros(pulses[0][0])], 0.0
    next_starts = [p[0] for p in pulses[1:]] + [n]
    for (start, stop, effort), next_start in zip(pulses, next_starts, strict=True):
        rise = _toward(level, effort, stop - start, config.onset_tau_s)
        level = rise[-1] if rise.size else level
        fall = _toward(level, 0.0, next_start - stop, config.offset_tau_s)
        level = fall[-1] if fall.size else level
        pieces += [rise, fall]
    return np.concatenate(pieces)


def _cue_intervals(labels: np.ndarray, intent: Intent) -> list[tuple[int, int]]:
    """``(start, stop)`` of every cue of ``intent``."""
    edges = np.diff(np.concatenate([[0], (labels == intent).astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1), strict=True))


def _react(config: SimulatorConfig, cue: int, n: int, rng: np.random.Generator) -> int:
    """Sample at which the muscles respond to a cue change at ``cue`` (a reaction time later)."""
    return min(cue + round(rng.uniform(*config.reaction_time_s) * SAMPLE_RATE_HZ), n)


def _log_fluctuation(config: SimulatorConfig, n: int, rng: np.random.Generator) -> np.ndarray:
    """Stationary AR(1) log-amplitude fluctuation, (n, 8), shared part plus per-channel part."""
    phi = np.exp(-1 / (config.fluctuation_tau_s * SAMPLE_RATE_HZ))
    sigma = config.fluctuation_sigma
    innovations = rng.standard_normal((n, N_CHANNELS + 1))
    start = phi * sigma * rng.standard_normal((1, N_CHANNELS + 1))
    ar = signal.lfilter([sigma * np.sqrt(1 - phi**2)], [1, -phi], innovations, axis=0, zi=start)[0]
    shared = config.fluctuation_shared
    return np.sqrt(shared) * ar[:, :1] + np.sqrt(1 - shared) * ar[:, 1:]


def _envelope(
    config: SimulatorConfig,
    subject: _Subject,
    session: _Session,
    condition: _Condition,
    labels: np.ndarray,
    rng: np.random.Generator,
) -> np.ndarray:
    """Unfiltered integer envelope (n, 8) of one recording (the formula in the module doc)."""
    n = labels.size
    activation = np.stack([_activation(config, labels, k, rng) for k in _ACTIVE], axis=1)
    physical = (
        subject.rest + condition.tone + activation @ (condition.scale[:, None] * subject.patterns)
    )
    mean = np.roll(physical, session.roll, axis=1)
    gain = session.gain * rng.lognormal(0, config.recording_gain_sigma, N_CHANNELS)
    drift = np.exp(np.linspace(0, 1, n)[:, None] * rng.normal(0, config.drift_sigma, N_CHANNELS))
    fluctuation = np.exp(_log_fluctuation(config, n, rng) - config.fluctuation_sigma**2 / 2)
    noise = np.maximum(1 + config.noise_cv * rng.standard_normal((n, N_CHANNELS)), 0)
    x = mean * gain * drift * fluctuation * noise
    return np.clip(np.rint(x), 0, VALUE_MAX).astype(np.int16)


def simulate(
    config: SimulatorConfig = SimulatorConfig(), *, filtering: MedianFilter = MedianFilter()
) -> RecordingSet:
    """All recordings of the config: subjects x sessions x conditions x recordings, in order."""
    recordings = []
    for s in range(config.n_subjects):
        subject = _subject(config, s)
        for i in range(len(config.sessions)):
            session = _session(config, s, i)
            for j in range(len(config.conditions)):
                condition = _condition(config, s, j)
                recordings += [
                    _recording(config, (s, i, j, r), subject, session, condition, filtering)
                    for r in range(config.recordings_per_condition)
                ]
    return RecordingSet(recordings)


def _recording(
    config: SimulatorConfig,
    index: tuple[int, int, int, int],
    subject: _Subject,
    session: _Session,
    condition: _Condition,
    filtering: MedianFilter,
) -> Recording:
    """One continuous capture, its generator keyed by (subject, session, condition, recording)."""
    s, i, j, r = index
    rng = _rng(config, _Key.RECORDING, *index)
    labels = _timeline(config, rng)
    envelope = filtering(_envelope(config, subject, session, condition, labels, rng))
    session_name, condition_name = config.sessions[i], config.conditions[j]
    rec_id = f"S{s + 1}/session{session_name}/{condition_name}/rec{r + 1}"
    return Recording(
        id=rec_id,
        dataset=DATASET,
        subject=f"S{s + 1}",
        session=session_name,
        condition=condition_name,
        envelope=envelope,
        labels=labels,
        motions=find_motions(labels),
        segments=(Segment(0, labels.size, rec_id, 0),),
        spans=((0, labels.size),),
        simulated=True,
        meta={
            "simulator": SIMULATOR,
            "seed": config.seed,
            "recording_index": r + 1,
            "rotation": session.roll,
            "median_kernel": filtering.kernel,
            "median_edge": filtering.edge,
        },
    )


def read_simulated(
    root: str | Path | None = None,
    *,
    filtering: MedianFilter = MedianFilter(),
    **config_fields: Any,
) -> RecordingSet:
    """Reader entry point: ``root`` is ignored (no files needed), options are config fields."""
    known = {f.name for f in fields(SimulatorConfig)}
    unknown = sorted(set(config_fields) - known)
    if unknown:
        raise ChatEMGError(f"simulated: unknown option(s) {unknown}; known: {sorted(known)}")
    try:
        config = SimulatorConfig(**config_fields)
    except ValueError as error:
        raise ChatEMGError(f"simulated: {error}") from None
    return simulate(config, filtering=filtering)


#: The one short recording that logged models' input examples are cut from (a model's example
#: is stored with it and shown to every user: it must never be a patient's data).
EXAMPLE = SimulatorConfig(
    n_subjects=1, sessions=("1",), conditions=("A",), recordings_per_condition=1,
    motions_per_recording=1,
)  # fmt: skip


def example_windows(n: int, length: int, intents: Collection[Intent] = ()) -> np.ndarray:
    """``n`` int64 windows ``(n, length, 8)`` of the :data:`EXAMPLE` recording, spread over
    the samples where one of ``intents`` is cued (over the whole recording when none is named):
    envelope integers as a logged model's input example."""
    recording = simulate(EXAMPLE)[0]
    fits = recording.labels[: max(recording.n_samples - length + 1, 0)]
    cued = np.isin(fits, [int(i) for i in intents]) if intents else np.ones(fits.size, bool)
    starts = np.flatnonzero(cued)
    if n < 1 or not starts.size:
        raise ValueError(f"no {n} windows of {length} steps in the example recording")
    picked = starts[np.linspace(0, starts.size - 1, n).astype(int)]
    return np.stack([recording.envelope[s : s + length] for s in picked]).astype(np.int64)
