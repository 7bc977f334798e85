"""The simulator: deterministic, shaped like the authors' protocol, and hard in the right ways."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pytest
from sklearn.neighbors import NearestCentroid

from chatemg.data.envelope import MedianFilter
from chatemg.data.motions import find_motions, label_runs
from chatemg.data.simulated import (
    EXAMPLE,
    SimulatorConfig,
    example_windows,
    read_simulated,
    simulate,
)
from chatemg.errors import ChatEMGError
from chatemg.intents import Intent
from chatemg.recording import (
    N_CHANNELS,
    SAMPLE_RATE_HZ,
    VALUE_MAX,
    Interval,
    Recording,
    RecordingSet,
)


@pytest.fixture(scope="module")
def recordings() -> RecordingSet:
    return simulate(SimulatorConfig())


def _cue_starts(labels: np.ndarray, intent: Intent) -> np.ndarray:
    """Samples at which a cue of ``intent`` begins."""
    is_cue = (labels == intent).astype(np.int8)
    return np.flatnonzero(np.diff(is_cue) == 1) + 1


def _pattern(recordings: RecordingSet, intent: Intent) -> np.ndarray:
    """Mean activity per channel above rest, over the settled part of every cue of ``intent``."""
    active, rest = [], []
    for rec in recordings:
        settled = np.zeros(rec.n_samples, dtype=bool)
        for start in _cue_starts(rec.labels, intent):
            settled[start + SAMPLE_RATE_HZ : start + 4 * SAMPLE_RATE_HZ] = True
        active.append(rec.envelope[settled])
        rest.append(rec.envelope[rec.labels == Intent.RELAX])
    return np.concatenate(active).mean(axis=0) - np.concatenate(rest).mean(axis=0)


def _best_roll(reference: np.ndarray, moved: np.ndarray) -> int:
    """The electrode roll (-3..4) that best aligns ``reference`` with ``moved``."""
    scores = [np.corrcoef(np.roll(reference, r), moved)[0, 1] for r in range(N_CHANNELS)]
    return (int(np.argmax(scores)) + 3) % N_CHANNELS - 3


def test_same_seed_gives_identical_arrays_and_another_seed_does_not() -> None:
    config = SimulatorConfig(n_subjects=2, recordings_per_condition=1)
    first, again = simulate(config), simulate(config)
    other = simulate(SimulatorConfig(seed=1, n_subjects=2, recordings_per_condition=1))
    assert first.ids == again.ids == other.ids
    for a, b, c in zip(first, again, other, strict=True):
        assert np.array_equal(a.envelope, b.envelope)
        assert np.array_equal(a.labels, b.labels)
        assert not np.array_equal(a.envelope, c.envelope)


def test_adding_subjects_and_sessions_leaves_existing_recordings_unchanged() -> None:
    small = simulate(SimulatorConfig(n_subjects=2, sessions=("1",), recordings_per_condition=1))
    large = simulate(SimulatorConfig(n_subjects=3, sessions=("1", "2"), recordings_per_condition=2))
    for rec in small:
        assert np.array_equal(rec.envelope, large[rec.id].envelope), rec.id
        assert np.array_equal(rec.labels, large[rec.id].labels), rec.id


def test_recordings_have_the_envelope_format(recordings: RecordingSet) -> None:
    for rec in recordings:
        assert rec.envelope.dtype == np.int16
        assert rec.envelope.shape == (rec.n_samples, N_CHANNELS)
        assert rec.envelope.min() >= 0 and rec.envelope.max() <= VALUE_MAX
        assert set(np.unique(rec.labels).tolist()) == {0, 1, 2}
        assert rec.dataset == "simulated" and rec.simulated
        assert rec.segments[0].capture == rec.id and rec.spans == ((0, rec.n_samples),)
        assert {"simulator", "seed", "recording_index", "rotation"} <= set(rec.meta)
    levels = np.concatenate([rec.envelope.ravel() for rec in recordings])
    assert 5 <= np.median(levels) <= 100, "rest-dominated recordings sit low"
    assert np.mean(levels == VALUE_MAX) < 0.002, "active channels rarely saturate"


def test_each_recording_follows_the_protocol(recordings: RecordingSet) -> None:
    for rec in recordings:
        assert rec.n_motions == 3 and rec.motions == find_motions(rec.labels)
        assert 58 <= rec.n_samples / SAMPLE_RATE_HZ <= 65
        assert [label for label, *_ in label_runs(rec.labels)] == [0] + [1, 0, 2, 0] * 3
    two = simulate(SimulatorConfig(n_subjects=1, motions_per_recording=2))
    assert {rec.n_motions for rec in two} == {2}
    assert all(38 <= rec.n_samples / SAMPLE_RATE_HZ <= 45 for rec in two)


def test_description_is_the_subject_session_condition_grid(recordings: RecordingSet) -> None:
    table = recordings.description
    assert len(table) == 5 * 2 * 2 * 3 and table["id"].is_unique
    grid = table.groupby(["subject", "session", "condition"]).size()
    assert grid.index.tolist() == [
        (f"S{s}", session, condition)
        for s in range(1, 6)
        for session in ("1", "2")
        for condition in ("A", "B")
    ]
    assert (grid == 3).all()
    chosen = recordings.select(subject="S2", session=2, condition="B")
    assert chosen.ids == ("S2/session2/B/rec1", "S2/session2/B/rec2", "S2/session2/B/rec3")
    assert chosen.description["recording_index"].tolist() == [1, 2, 3]


def test_later_sessions_rotate_the_electrodes(recordings: RecordingSet) -> None:
    matches = 0
    for s in range(1, 6):
        first = recordings.select(subject=f"S{s}", session="1", condition="A")
        second = recordings.select(subject=f"S{s}", session="2", condition="A")
        assert set(first.description["rotation"]) == {0}
        (roll,) = set(second.description["rotation"])
        assert roll in (-1, 1)
        moved = _best_roll(_pattern(first, Intent.OPEN), _pattern(second, Intent.OPEN))
        matches += moved == roll
    assert matches >= 4


def test_muscles_respond_after_a_reaction_time(recordings: RecordingSet) -> None:
    early, late = [], []
    for rec in recordings:
        total = rec.envelope.sum(axis=1)
        for start in _cue_starts(rec.labels, Intent.OPEN):
            early.append(total[start : start + 10].mean())
            late.append(total[start + 100 : start + 110].mean())
    assert np.mean(early) < 0.5 * np.mean(late)


def test_condition_b_raises_tone_and_changes_intent_amplitude(recordings: RecordingSet) -> None:
    for s in range(1, 6):
        a = recordings.select(subject=f"S{s}", session="1", condition="A")
        b = recordings.select(subject=f"S{s}", session="1", condition="B")
        rest_a = np.concatenate([r.envelope[r.labels == Intent.RELAX] for r in a]).mean()
        rest_b = np.concatenate([r.envelope[r.labels == Intent.RELAX] for r in b]).mean()
        assert rest_b > rest_a + 3
        open_a, open_b = _pattern(a, Intent.OPEN).sum(), _pattern(b, Intent.OPEN).sum()
        assert abs(np.log(open_b / open_a)) > 0.05


def _tail_means(
    rec: Recording, motions: Sequence[Interval], tail: int = 32
) -> tuple[np.ndarray, np.ndarray]:
    """Mean of the last ``tail`` samples of every window inside ``motions``, and its label."""
    length, stride = 256, 16
    starts = [s for a, b in motions for s in range(a, b - length + 1, stride)]
    features = np.stack([rec.envelope[s + length - tail : s + length].mean(0) for s in starts])
    return features, rec.labels[np.array(starts) + length - 1]


def test_intents_are_separable_but_not_perfectly(recordings: RecordingSet) -> None:
    scores = []
    for rec in recordings.select(session="1", condition="A"):
        support, query = _tail_means(rec, rec.motions[:1]), _tail_means(rec, rec.motions[1:])
        scores.append(NearestCentroid().fit(*support).score(*query))
    # Measured for seeds 0-2: mean 0.84, best 0.88. Lag-free, noise-free signals reach 0.97;
    # open and close sharing one pattern drop it to 0.73.
    assert 0.75 < np.mean(scores) < 0.93
    assert max(scores) < 0.97


def test_read_simulated_forwards_options_and_ignores_root() -> None:
    filtered = read_simulated("/nonexistent", n_subjects=1, sessions=[1], conditions=["A"])
    raw = read_simulated(
        None, filtering=MedianFilter(kernel=1), n_subjects=1, sessions=[1], conditions=["A"]
    )
    assert filtered.ids == raw.ids == tuple(f"S1/session1/A/rec{r}" for r in (1, 2, 3))
    assert filtered[0].meta["median_kernel"] == 9 and raw[0].meta["median_kernel"] == 1
    assert not np.array_equal(filtered[0].envelope, raw[0].envelope)
    assert np.array_equal(filtered[0].envelope, MedianFilter()(raw[0].envelope))


def test_bad_options_are_user_errors() -> None:
    with pytest.raises(ChatEMGError, match="unknown option"):
        read_simulated(n_subject=2)
    with pytest.raises(ChatEMGError, match="condition_effects"):
        read_simulated(condition_effects=[["B", 40.0, 0.8], ["B", 0.0, 1.0]])
    with pytest.raises(ValueError, match="low <= high"):
        SimulatorConfig(reaction_time_s=(0.5, 0.2))


def test_params_are_loggable() -> None:
    config = SimulatorConfig(sessions=[1, 2], condition_effects=[["B", 40, 0.8]])
    assert config.params()["sessions"] == ("1", "2") and config.params()["seed"] == 0
    assert config == SimulatorConfig() and hash(config) == hash(SimulatorConfig())


def test_example_windows_start_where_their_intent_is_cued() -> None:
    """A logged model's input example: the same envelope integers every time, cut where the
    model's intent is cued (anywhere for none named)."""
    recording = simulate(EXAMPLE)[0]
    windows = example_windows(3, 32, [Intent.CLOSE])
    assert windows.shape == (3, 32, 8) and windows.dtype == np.int64
    starts = [_find(recording.envelope, w) for w in windows]
    assert all(recording.labels[s] == Intent.CLOSE for s in starts) and len(set(starts)) == 3
    np.testing.assert_array_equal(windows, example_windows(3, 32, [Intent.CLOSE]))
    assert example_windows(2, 256).shape == (2, 256, 8)
    with pytest.raises(ValueError, match="no 1 windows"):
        example_windows(1, recording.n_samples + 1)


def _find(envelope: np.ndarray, window: np.ndarray) -> int:
    """The first sample at which ``window`` is ``envelope``'s run."""
    n = len(window)
    return next(
        i for i in range(len(envelope) - n + 1) if np.array_equal(envelope[i : i + n], window)
    )
