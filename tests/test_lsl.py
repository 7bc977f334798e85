"""Live input end to end: an LSL outlet on this machine replays a recording, chatemg-infer --lsl
predicts from it, and its predictions are the causal replay's. LSL is confined to the machine
(loopback) by a liblsl config file ($LSLAPICFG): IPv4 only, multicast scope ``machine``,
127.0.0.1 as the only known peer."""

import threading
import uuid

import numpy as np
import pandas as pd
import pytest

from chatemg.classifiers.linear import LDAClassifier
from chatemg.cli.infer import main as infer_main
from chatemg.data.causal import StreamRecipe
from chatemg.session.bundle import Bundle
from chatemg.session.stream import replay

from builders import envelope_for, protocol_labels

LOOPBACK_CONFIG = """\
[ports]
IPv6 = disable
[multicast]
ResolveScope = machine
[lab]
KnownPeers = {127.0.0.1}
"""


@pytest.fixture(scope="module")
def pylsl(tmp_path_factory):
    """pylsl confined to this machine; a clean skip where it or its liblsl is missing."""
    config = tmp_path_factory.mktemp("lsl") / "lsl_api.cfg"
    config.write_text(LOOPBACK_CONFIG)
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
