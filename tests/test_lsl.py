"""Live input end to end: an LSL outlet on this machine replays a recording, chatemg-infer --lsl
predicts from it, and its predictions are the causal replay's. LSL is confined to the machine
(loopback) by a liblsl config file ($LSLAPICFG): IPv4 only, multicast scope ``machine``,
127.0.0.1 as the only known peer. The loop itself (``session.live.pump``) is also driven by a
scripted inlet: it never waits for a chunk, maps stamps by the time correction, rounds float
samples and publishes the probabilities."""

import json
import threading
import uuid

import numpy as np
import pandas as pd
import pytest

from chatemg.classifiers.linear import LDAClassifier
from chatemg.cli.infer import main as infer_main
from chatemg.data.causal import StreamRecipe
from chatemg.session.bundle import Bundle
from chatemg.session.live import (
    LIVE_COLUMNS,
    MACHINE_ONLY_CONFIG,
    OUTLET_CHANNELS,
    POLL_S,
    input_sample,
    pump,
)
from chatemg.session.stream import PROBABILITY_COLUMNS, Predictor, replay

from builders import envelope_for, protocol_labels


@pytest.fixture(scope="module")
def pylsl(tmp_path_factory):
    """pylsl confined to this machine; a clean skip where it or its liblsl is missing."""
    config = tmp_path_factory.mktemp("lsl") / "lsl_api.cfg"
    config.write_text(MACHINE_ONLY_CONFIG)
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("LSLAPICFG", str(config))  # read by liblsl at its first use
        try:
            import pylsl
        except (ImportError, RuntimeError, OSError) as exc:
            pytest.skip(f"pylsl unusable ({type(exc).__name__}: {exc}); pip install pylsl")
        yield pylsl


@pytest.fixture
def bundle(tmp_path):
    labels = protocol_labels(motions=2)
    envelope = StreamRecipe().apply(envelope_for(labels, seed=1))
    starts = np.random.default_rng(0).integers(0, len(labels) - 64, 300)
    x = np.stack([envelope[s : s + 64] for s in starts])
    classifier = LDAClassifier().fit(x, labels[starts + 63])
    return Bundle(classifier, "lda", 64, {"stream": StreamRecipe().params()})


def _outlet(pylsl, name: str, samples: np.ndarray | None, stop: threading.Event) -> None:
    """An 8-channel 100 Hz outlet that pushes ``samples`` once a consumer is connected."""
    info = pylsl.StreamInfo(name, "EMG", 8, 100, "float32", f"test-{name}")
    outlet = pylsl.StreamOutlet(info)
    if samples is not None and outlet.wait_for_consumers(30):
        for start in range(0, len(samples), 100):
            outlet.push_chunk(samples[start : start + 100].astype(np.float32).tolist())
    stop.wait(60)


def _serve(pylsl, samples):
    name = f"chatemg-test-{uuid.uuid4().hex[:8]}"
    stop = threading.Event()
    thread = threading.Thread(target=_outlet, args=(pylsl, name, samples, stop), daemon=True)
    thread.start()
    return name, stop, thread


def test_lsl_loopback_predictions_equal_the_causal_replay(pylsl, bundle, tmp_path, capsys):
    labels = protocol_labels(motions=2)
    emg = envelope_for(labels, seed=3)
    folder = bundle.save(tmp_path / "bundle")
    name, stop, thread = _serve(pylsl, emg)
    out = tmp_path / "live.csv"
    try:
        code = infer_main(
            [str(folder), "--lsl", name, "--max-samples", str(len(emg)), "--max-seconds", "60",
             "--lsl-timeout", "10", "--every", "3", "--out", str(out), "--json"]
        )  # fmt: skip
    finally:
        stop.set()
        thread.join(5)
    assert code == 0, capsys.readouterr().err
    live = pd.read_csv(out)
    expected = replay(bundle, emg, every=3, stream=bundle.stream_recipe().stream()).predictions
    assert len(live) == len(expected) > 0
    for column in ("step", "intent", "state"):
        np.testing.assert_array_equal(live[column], expected[column])
    assert live["lsl_time"].notna().all()  # each prediction stamped with its sample's LSL time


def test_a_missing_lsl_stream_is_one_line(pylsl, bundle, tmp_path, capsys):
    folder = bundle.save(tmp_path / "bundle")
    code = infer_main([str(folder), "--lsl", "chatemg-no-such-stream", "--lsl-timeout", "1"])
    err = capsys.readouterr().err.strip()
    assert code == 2
    expected = "no LSL stream named 'chatemg-no-such-stream' found within 1 s"
    assert err == f"chatemg-infer: error: {expected}"


def test_a_silent_lsl_stream_is_one_line(pylsl, bundle, tmp_path, capsys):
    folder = bundle.save(tmp_path / "bundle")
    name, stop, thread = _serve(pylsl, None)
    try:
        code = infer_main([str(folder), "--lsl", name, "--lsl-timeout", "2"])
    finally:
        stop.set()
        thread.join(5)
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert err == [f"chatemg-infer: error: LSL stream {name!r} sent no sample within 2 s"]


# ---- the loop itself, on a scripted inlet: how it pulls, stamps, rounds and publishes ----------
class ScriptedInlet:
    """An inlet whose samples arrive in ``bursts``: each other ``pull_chunk`` finds the next
    burst buffered, the others find nothing, and ``pull_sample`` then delivers one sample (as
    liblsl does once it arrives). Every pull's timeout is recorded."""

    def __init__(self, samples, stamps, correction=0.0, burst=3):
        self.queue = list(zip(np.asarray(samples).tolist(), stamps, strict=True))
        self.correction, self.burst = correction, burst
        self.chunk_timeouts, self.sample_timeouts, self.pulls = [], [], 0

    def pull_chunk(self, timeout, max_samples):
        self.chunk_timeouts.append(timeout)
        self.pulls += 1
        if self.pulls % 2:
            return [], []
        taken = self.queue[: min(self.burst, max_samples)]
        del self.queue[: len(taken)]
        return [s for s, _ in taken], [t for _, t in taken]

    def pull_sample(self, timeout):
        self.sample_timeouts.append(timeout)
        return self.queue.pop(0) if self.queue else (None, None)

    def time_correction(self, timeout):
        value = self.correction() if callable(self.correction) else self.correction
        if value is None:
            raise RuntimeError("the operation failed due to a timeout.")  # as pylsl's
        return value


class RecordingOutlet:
    def __init__(self):
        self.pushed = []

    def push_sample(self, values, stamp):
        self.pushed.append((list(values), stamp))


class Clock:
    """A clock that moves ``step`` seconds per reading."""

    def __init__(self, start=0.0, step=0.001):
        self.now, self.step = start, step

    def __call__(self):
        self.now += self.step
        return self.now


def pumped(bundle, samples, stamps, every=1, step=0.001, **inlet_options):
    inlet, outlet = ScriptedInlet(samples, stamps, **inlet_options), RecordingOutlet()
    predictor = Predictor(bundle, every, bundle.stream_recipe().stream())
    rows = pump(
        inlet, outlet, predictor, Clock(1000.0, step), name="scripted", max_samples=len(samples)
    )
    return inlet, outlet, pd.DataFrame(rows, columns=LIVE_COLUMNS)


@pytest.fixture(scope="module")
def stream_samples():
    emg = envelope_for(protocol_labels(motions=1), seed=3)[300:900]  # relax, then open
    return emg, 5.0 + np.arange(len(emg)) / 100.0


def test_the_loop_never_waits_for_a_chunk_only_for_the_next_sample(bundle, stream_samples):
    emg, stamps = stream_samples
    inlet, outlet, live = pumped(bundle, emg, stamps, every=2)
    assert set(inlet.chunk_timeouts) == {0.0}  # what is buffered, taken without waiting
    assert inlet.sample_timeouts and max(inlet.sample_timeouts) <= POLL_S  # then one sample
    expected = replay(bundle, emg, every=2, stream=bundle.stream_recipe().stream()).predictions
    for column in ("step", "intent", "state"):  # every sample, in order, once
        np.testing.assert_array_equal(live[column], expected[column])
    assert len(outlet.pushed) == len(live)


def test_stamps_are_mapped_to_the_local_clock_by_the_time_correction(bundle, stream_samples):
    emg, stamps = stream_samples
    _, outlet, live = pumped(bundle, emg, stamps, correction=100.0)
    source = stamps[live["step"].to_numpy()]  # the sample that completed each window
    np.testing.assert_allclose(live["source_time"], source)
    np.testing.assert_allclose(live["lsl_time"], source + 100.0)
    np.testing.assert_allclose([stamp for _, stamp in outlet.pushed], source + 100.0)
    assert (live["delay_ms"] > 0).all()  # published after its sample, on the same clock


def test_the_time_correction_is_read_again_and_its_absence_is_one_warning(bundle, stream_samples):
    emg, stamps = stream_samples
    readings = iter([None, *range(2, 1000)])  # no estimate at first, then 2, 3, ...
    with pytest.warns(UserWarning, match="answered no clock query"):
        _, _, live = pumped(bundle, emg, stamps, step=0.01, correction=lambda: next(readings))
    offsets = np.round(live["lsl_time"] - live["source_time"], 6)
    assert offsets.iloc[0] == 0.0  # the two clocks taken as one until an estimate comes
    assert len(set(offsets)) >= 2 and offsets.is_monotonic_increasing  # read again as it runs


def test_float_samples_are_rounded_not_truncated(bundle, stream_samples):
    assert input_sample([12.6, 12.4, 12.5, 13.5, 0.2, 998.7, 3.0, 7.0]).tolist() == [
        13, 12, 12, 14, 0, 999, 3, 7,
    ]  # fmt: skip
    assert input_sample([12.6] * 8, raw=True).tolist() == [12.6] * 8  # raw: the recipe rounds
    emg, stamps = stream_samples
    offset = np.where(np.arange(emg.size).reshape(emg.shape) % 2, -0.4, 0.4)
    _, _, live = pumped(bundle, emg + offset, stamps)  # 12.6 for 13, 13.4 for 13, ...
    expected = replay(bundle, emg, stream=bundle.stream_recipe().stream()).predictions
    truncated = replay(
        bundle, np.trunc(emg + offset), stream=bundle.stream_recipe().stream()
    ).predictions
    probabilities = list(PROBABILITY_COLUMNS)
    np.testing.assert_array_equal(live[probabilities], expected[probabilities])
    assert not np.array_equal(truncated[probabilities], expected[probabilities])


def test_the_outlet_carries_intent_state_and_probabilities(bundle, stream_samples):
    emg, stamps = stream_samples
    _, outlet, live = pumped(bundle, emg, stamps)
    assert OUTLET_CHANNELS == ("intent", "state", "p_relax", "p_open", "p_close")
    pushed = np.array([values for values, _ in outlet.pushed])
    assert pushed.shape == (len(live), 5)
    np.testing.assert_array_equal(pushed[:, :2], live[["intent", "state"]])
    np.testing.assert_allclose(pushed[:, 2:], live[list(PROBABILITY_COLUMNS)])
    np.testing.assert_allclose(pushed[:, 2:].sum(axis=1), 1.0)
    np.testing.assert_array_equal(np.argmax(pushed[:, 2:], axis=1), live["intent"])
    assert len(np.unique(live["intent"])) >= 2


# ---- and on a real LSL loopback ------------------------------------------------------------
def _paced_outlet(pylsl, name, samples, stop):
    """An outlet that pushes ``samples`` one at a time at 100 Hz, as a device does."""
    outlet = pylsl.StreamOutlet(pylsl.StreamInfo(name, "EMG", 8, 100, "float32", f"t-{name}"))
    if outlet.wait_for_consumers(30):
        start = pylsl.local_clock()
        for i, sample in enumerate(samples.astype(np.float32).tolist()):
            pause = start + i / 100.0 - pylsl.local_clock()
            if pause > 0:
                stop.wait(pause)
            outlet.push_sample(sample)
    stop.wait(60)


def _intent_reader(pylsl, name, got, stop):
    """Reads ``name-intent`` until ``stop``: its info and (values, stamp, arrival) per sample."""
    found = pylsl.resolve_byprop("name", name + "-intent", minimum=1, timeout=20)
    if not found:
        return
    inlet = pylsl.StreamInlet(found[0])
    got["info"] = inlet.info(timeout=5)
    while not stop.is_set():
        values, stamp = inlet.pull_sample(timeout=0.2)
        if values is not None:
            got.setdefault("samples", []).append((values, stamp, pylsl.local_clock()))


def test_a_live_intent_is_published_with_its_probabilities_and_its_delay(
    pylsl, bundle, tmp_path, capsys
):
    emg = envelope_for(protocol_labels(motions=1), seed=3)[:300]  # 3 s at 100 Hz
    folder = bundle.save(tmp_path / "bundle")
    name, stop, got = f"chatemg-test-{uuid.uuid4().hex[:8]}", threading.Event(), {}
    threads = [
        threading.Thread(target=_paced_outlet, args=(pylsl, name, emg, stop), daemon=True),
        threading.Thread(target=_intent_reader, args=(pylsl, name, got, stop), daemon=True),
    ]
    for thread in threads:
        thread.start()
    out = tmp_path / "live.csv"
    try:
        code = infer_main(
            [str(folder), "--lsl", name, "--max-samples", str(len(emg)), "--max-seconds", "60",
             "--lsl-timeout", "10", "--out", str(out), "--json"]
        )  # fmt: skip
    finally:
        stop.wait(0.5)  # the last intents' way to the reader
        stop.set()
        for thread in threads:
            thread.join(5)
    captured = capsys.readouterr()
    assert code == 0, captured.err
    summary = json.loads(captured.out.strip().splitlines()[-1])
    live = pd.read_csv(out)
    assert len(live) == len(emg) - 63
    # each intent's source sample -> published delay, summarised (how small it is depends on
    # the machine's load: benchmarks/lsl_loopback.py measures it; the scripted-inlet tests
    # check the loop itself never waits for a chunk)
    assert (live["delay_ms"] >= 0).all()
    assert summary["delay_ms"]["median"] == pytest.approx(live["delay_ms"].median())
    info = got["info"]
    assert info.channel_count() == 5 and info.channel_format() == pylsl.cf_float32
    channel, labels = info.desc().child("channels").child("channel"), []
    while not channel.empty():
        labels.append(channel.child_value("label"))
        channel = channel.next_sibling()
    assert tuple(labels) == OUTLET_CHANNELS
    received = {stamp: values for values, stamp, _ in got.get("samples", [])}
    assert len(received) > len(live) / 2  # the reader joins a little after the first intents
    stamps = live["lsl_time"].to_numpy()
    for stamp, values in received.items():
        # the CSV's stamp and the inlet's agree to a microsecond, not to their last digit:
        # rounding both to 6 places split a pair at a rounding edge now and then
        nearest = int(np.argmin(np.abs(stamps - stamp)))
        assert abs(stamps[nearest] - stamp) < 1e-6
        row = live.iloc[nearest]
        assert values[:2] == [row["intent"], row["state"]]
        np.testing.assert_allclose(values[2:], row[list(PROBABILITY_COLUMNS)], rtol=1e-6)


def test_the_loopback_benchmark_measures_source_sample_to_published_intent(pylsl, capsys):
    """benchmarks/lsl_loopback.py end to end at a tiny size: every intent reaches its reader
    and each delay is timed (its measured numbers: benchmarks/lsl_loopback.md)."""
    from builders import load_benchmark

    benchmark = load_benchmark("lsl_loopback")
    assert benchmark.main(["--json", "--seconds", "2", "--window", "64"]) == 0
    row = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert row["samples_pushed"] == 200 and row["predictions"] == 200 - 63
    assert row["intents_received"] == row["predictions"]
    for key in ("delay_ms", "classifier_ms", "added_delay_ms", "loop_delay_ms"):
        assert set(row[key]) == {"median", "p95", "max"} and row[key]["median"] >= 0
    assert row["added_delay_ms"]["median"] <= row["delay_ms"]["median"]
    assert abs(row["time_correction_ms"]) < 5  # one machine: one clock
    assert {"cpu", "cores", "load_before", "load_after"} <= set(row["machine"])
    assert row["command"].startswith("python benchmarks/lsl_loopback.py")
