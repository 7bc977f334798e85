"""Window boundaries and labels, generator chunks, and the support/query split."""

import numpy as np
import pytest

from chatemg.errors import WindowError
from chatemg.generators.interface import IntentGenerator
from chatemg.intents import INTENTS, Intent
from chatemg.protocol.splits import split_support_query
from chatemg.protocol.windows import (
    WindowSpec,
    chunk_window_origins,
    chunk_windows,
    extract_windows,
    intent_chunks,
    single_intent_mask,
)
from chatemg.recording import Recording, Segment


def make_recording(labels, spans, segments=None, motions=None) -> Recording:
    labels = np.asarray(labels, dtype=np.int8)
    n = labels.size
    envelope = np.tile(np.arange(n, dtype=np.int16)[:, None] % 1000, (1, 8))
    segments = segments or tuple(Segment(a, b, f"f{i}", 0) for i, (a, b) in enumerate(spans))
    return Recording(
        id="r",
        dataset="test",
        subject="s",
        session="1",
        condition="A",
        envelope=envelope,
        labels=labels,
        motions=motions or ((0, n),),
        segments=segments,
        spans=tuple(spans),
    )


def test_window_label_is_its_last_sample_and_transitions_are_kept():
    labels = [0] * 10 + [1] * 10
    rec = make_recording(labels, [(0, 20)])
    w = extract_windows(rec, [(0, 20)], WindowSpec(length=5, stride=1))
    assert len(w) == 16
    np.testing.assert_array_equal(w.y, np.asarray(labels)[w.ends])
    assert w.y[6] == 1 and w.ends[6] == 10  # first window ending after the change
    np.testing.assert_array_equal(w.x[0, :, 0], [0, 1, 2, 3, 4])


def test_single_intent_option_drops_mixed_windows():
    rec = make_recording([0] * 10 + [1] * 10, [(0, 20)])
    w = extract_windows(rec, [(0, 20)], WindowSpec(length=5, stride=1, single_intent=True))
    assert len(w) == 12
    assert all(
        len(set(x)) == 1
        for x in np.asarray([0] * 10 + [1] * 10)[w.ends[:, None] - np.arange(5)[::-1]]
    )


def test_single_intent_mask_marks_the_windows_the_single_intent_option_keeps():
    rec = make_recording([0] * 10 + [1] * 4 + [2] * 10, [(0, 24)])
    every = extract_windows(rec, [(0, 24)], WindowSpec(length=5, stride=1))
    pure = extract_windows(rec, [(0, 24)], WindowSpec(length=5, stride=1, single_intent=True))
    mask = single_intent_mask(rec, every)
    np.testing.assert_array_equal(every.ends[mask], pure.ends)
    assert mask.sum() == 6 + 0 + 6  # the 4-sample open run holds no 5-sample window
    assert single_intent_mask(rec, extract_windows(rec, [(0, 3)], WindowSpec(5))).size == 0


def test_windows_never_cross_a_span_edge_nor_leave_the_region():
    rec = make_recording([0] * 30, [(0, 12), (12, 30)])
    w = extract_windows(rec, [(0, 30)], WindowSpec(length=5, stride=1))
    starts = w.ends - 4
    assert not np.any((starts < 12) & (w.ends >= 12))
    assert len(w) == (12 - 5 + 1) + (18 - 5 + 1)
    region = extract_windows(rec, [(14, 22)], WindowSpec(length=5, stride=1))
    assert region.ends.min() - 4 >= 14 and region.ends.max() < 22


def test_stride_and_unlabelled_samples():
    rec = make_recording([0] * 9 + [-1] + [0] * 10, [(0, 20)])
    w = extract_windows(rec, [(0, 20)], WindowSpec(length=4, stride=3))
    assert list(w.ends) == [3, 6, 12, 15, 18]  # the window ending at 9 carries no intent


def test_chunks_stay_inside_one_capture_and_rejoin_split_files():
    labels = [0] * 5 + [1] * 6 + [0] * 5
    segments = (Segment(0, 5, "rest", 0), Segment(5, 11, "open", 0), Segment(11, 16, "rest", 5))
    rec = make_recording(labels, [(0, 16)], segments=segments)
    relax = intent_chunks(rec, Intent.RELAX, min_length=8)
    assert len(relax) == 1 and len(relax[0]) == 10
    np.testing.assert_array_equal(relax[0][:, 0], list(range(5)) + list(range(11, 16)))
    assert intent_chunks(rec, Intent.OPEN, min_length=7) == []
    assert len(intent_chunks(rec, Intent.OPEN, min_length=6)) == 1


def test_chunks_restricted_to_regions_keep_only_their_samples():
    labels = [0] * 20
    rec = make_recording(labels, [(0, 20)], motions=((0, 8), (8, 20)))
    (query,) = intent_chunks(rec, Intent.RELAX, min_length=5, regions=[(8, 20)])
    np.testing.assert_array_equal(query[:, 0], range(8, 20))
    pieces = intent_chunks(rec, Intent.RELAX, min_length=3, regions=[(0, 4), (12, 15)])
    assert [p[0, 0] for p in pieces] == [0, 12] and [len(p) for p in pieces] == [4, 3]
    assert intent_chunks(rec, Intent.RELAX, min_length=5, regions=[(0, 4), (12, 15)]) == []


def test_chunk_windows_cut_every_stride_and_skip_short_chunks():
    chunk = np.tile(np.arange(10, dtype=np.int16)[:, None], (1, 8))
    x = chunk_windows([chunk, chunk[:3]], length=4, stride=3)
    assert x.shape == (3, 4, 8)
    np.testing.assert_array_equal(x[:, 0, 0], [0, 3, 6])
    assert chunk_windows([chunk[:3]], length=4, stride=1).shape == (0, 4, 8)


def test_window_origins_name_the_chunk_and_first_sample_of_each_window_in_order():
    chunk = np.tile(np.arange(10, dtype=np.int16)[:, None], (1, 8))
    chunks = [chunk, chunk[:3], chunk[:7]]
    origins = chunk_window_origins(chunks, length=4, stride=3)
    windows = chunk_windows(chunks, length=4, stride=3)
    assert origins.tolist() == [[0, 0], [0, 3], [0, 6], [2, 0], [2, 3]]
    np.testing.assert_array_equal(windows[:, 0, 0], origins[:, 1])
    assert chunk_window_origins([chunk[:3]], length=4, stride=1).shape == (0, 2)


def test_support_is_the_first_motion_and_query_the_rest():
    labels = ([0] * 10 + [1] * 10 + [0] * 10 + [2] * 10) * 3
    rec = make_recording(labels, [(0, 120)], motions=((0, 40), (40, 80), (80, 120)))
    split = split_support_query(rec, WindowSpec(length=8, stride=2))
    assert split.support.ends.max() < 40
    assert split.query.ends.min() - 7 >= 40
    assert set(split.support.y) == {0, 1, 2}


def test_split_errors_say_what_is_missing():
    labels = [0] * 10 + [1] * 10 + [2] * 3 + [0] * 17
    rec = make_recording(labels * 2, [(0, 80)], motions=((0, 40), (40, 80)))
    with pytest.raises(WindowError, match="no 8-sample window of intent"):
        split_support_query(rec, WindowSpec(length=8, stride=1, single_intent=True))
    one = make_recording(labels, [(0, 40)])
    with pytest.raises(WindowError, match="1 motion"):
        split_support_query(one, WindowSpec(length=8))
    with pytest.raises(WindowError, match="no 64-sample window"):
        split_support_query(rec, WindowSpec(length=64))


def test_prompt_sources_need_only_a_single_intent_prompt():
    from chatemg.synthesis import prompt_sources

    labels = [0] * 12 + [1] * 8 + [0] * 10 + [2] * 10  # relax runs shorter than a window
    rec = make_recording(labels * 2, [(0, 80)], motions=((0, 40), (40, 80)))
    relax = prompt_sources(rec, 0, length=16, prompt_length=6)
    # windows start at 0..24 in the support motion; prompts [s, s+6) all relax: s in 0..6, 20..24
    assert len(relax) == 7 + 5
    # the envelope holds each sample's index, so the prompts' samples can be checked directly
    assert (np.asarray(labels * 2)[relax[:, :6, 0]] == 0).all()
    assert not (np.asarray(labels * 2)[relax[:, :, 0]] == 0).all()  # tails may leave relax


class _EchoGenerator(IntentGenerator):
    """Returns its windows unchanged: shows which real windows a generator is handed."""

    def fit(self, chunks, seed, logger=False, checkpoint_dir=None):
        pass

    def complete(self, windows, prompt_length, seed):
        return windows


def test_augmentations_are_labelled_by_the_real_continuation_they_keep():
    from chatemg.generators.augmentation import Jitter
    from chatemg.synthesis import synthesize

    labels = np.asarray(([0] * 12 + [1] * 8 + [0] * 10 + [2] * 20) * 2)
    rec = make_recording(labels, [(0, 100)], motions=((0, 50), (50, 100)))
    identity_jitter = Jitter(sigma=0.0, scale_sigma=0.0)  # keeps the real continuation as is
    by_generator = {}
    for name, generator in {"jitter": identity_jitter, "model": _EchoGenerator()}.items():
        out = synthesize(rec, {i: generator for i in INTENTS}, 30, 16, 6, seed=0)
        by_generator[name] = out
        assert np.bincount(out.y, minlength=3).tolist() == [30, 30, 30]
    jitter, model = by_generator["jitter"], by_generator["model"]
    # the sample index is the envelope: an augmented window's last real sample has its label
    np.testing.assert_array_equal(labels[jitter.x[:, -1, 0]], jitter.y)
    # a model generator sees only the prompt, which is all of its intent; its tails may leave it
    assert (labels[model.x[:, :6, 0]] == model.y[:, None]).all()
    assert (labels[model.x[:, -1, 0]] != model.y).any()


class _ShiftingGenerator(_EchoGenerator):
    """Adds ``shift`` to the generated steps: a sampling setting with the same weights."""

    def __init__(self, shift: int) -> None:
        self.shift = shift

    def sampling_settings(self):
        return {"shift": self.shift}

    def complete(self, windows, prompt_length, seed):
        out = windows.copy()
        out[:, prompt_length:] += self.shift
        return out


def test_stored_synthetic_windows_are_keyed_by_the_sampling_settings(tmp_path):
    """A temperature ablation reuses trained weights (one reuse key), not another's windows."""
    from chatemg.synthesis import synthesize
    from chatemg.zoo.store import GeneratorStore

    labels = np.asarray(([0] * 12 + [1] * 8 + [0] * 10 + [2] * 20) * 2)
    rec = make_recording(labels, [(0, 100)], motions=((0, 50), (50, 100)))
    store = GeneratorStore(tmp_path / "store")
    keys = dict.fromkeys(INTENTS, "same-trained-weights")

    def draw(shift):
        generators = dict.fromkeys(INTENTS, _ShiftingGenerator(shift))
        return synthesize(rec, generators, 5, 16, 6, seed=0, store=store, keys=keys).x

    base, shifted = draw(0), draw(100)
    np.testing.assert_array_equal(shifted[:, 6:], base[:, 6:] + 100)
    np.testing.assert_array_equal(draw(0), base)  # the same settings read the stored windows


class _GroupingEcho(_EchoGenerator):
    """An echo that asks for several completions of each drawn prompt."""

    completions_per_prompt = 4


def test_synthesize_completes_each_drawn_prompt_completions_per_prompt_times():
    from chatemg.synthesis import prompt_sources, synthesize

    labels = np.asarray(([0] * 12 + [1] * 8 + [0] * 10 + [2] * 20) * 2)
    rec = make_recording(labels, [(0, 100)], motions=((0, 50), (50, 100)))
    out = synthesize(rec, dict.fromkeys(INTENTS, _GroupingEcho()), 10, 16, 6, seed=0)
    assert np.bincount(out.y, minlength=3).tolist() == [10, 10, 10]
    for intent in INTENTS:  # 3 drawn prompts, 4 completions each, the first 10 kept
        x = out.x[out.y == intent]
        groups = [x[i : i + 4] for i in range(0, 10, 4)]
        assert all((g == g[0]).all() for g in groups)  # the echo repeats its prompt's window
        assert len(x) == 10
    balanced = synthesize(rec, dict.fromkeys(INTENTS, _GroupingEcho()), 9, 16, 6, seed=0)
    x = balanced.x[balanced.y == INTENTS[0]]  # 9 at up to 4 a prompt: 3 prompts x 3, none spare
    assert len(x) == 9 and all((x[i : i + 3] == x[i]).all() for i in range(0, 9, 3))
    # one completion per prompt: n independent draws, the random stream of ungrouped sampling
    ungrouped = synthesize(rec, dict.fromkeys(INTENTS, _EchoGenerator()), 3, 16, 6, seed=0)
    sources = prompt_sources(rec, INTENTS[0], 16, 6)
    picks = np.random.default_rng(0).integers(0, len(sources), size=3)
    np.testing.assert_array_equal(ungrouped.x[ungrouped.y == INTENTS[0]], sources[picks])


class _LikelihoodEcho(_EchoGenerator):
    """An echo with a context length and an NLL that keeps the windows it was asked about."""

    def __init__(self) -> None:
        self.asked = []

    def context_length(self):
        return 7

    def nll(self, windows):
        self.asked.append(windows.shape)
        return 1.5


def test_quality_asks_the_generator_for_its_nll_on_windows_of_its_context_length():
    from chatemg.synthesis import continuation_quality

    labels = np.asarray(([0] * 12 + [1] * 8 + [0] * 10 + [2] * 20) * 2)
    rec = make_recording(labels, [(0, 100)], motions=((0, 50), (50, 100)))
    train = [rec.envelope[a : a + 20] for a in range(0, 80, 4)]  # enough for the baselines
    likelihood = _LikelihoodEcho()
    quality = continuation_quality(rec, Intent.CLOSE, likelihood, train, 16, 6, 10, seed=0)
    # the query's close run (20 samples) cut into windows of context_length() + 1 = 8 steps
    assert likelihood.asked == [(2, 8, 8)] and quality.nll == 1.5
    without = continuation_quality(rec, Intent.CLOSE, _EchoGenerator(), train, 16, 6, 10, seed=0)
    assert without.nll is None  # no likelihood: IntentGenerator.nll's default
