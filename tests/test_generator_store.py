"""The reuse store: keys follow config and data, entries appear whole or not at all."""

import numpy as np
import pytest

from chatemg.generators.store import GeneratorStore, chunks_digest, content_key


def test_key_changes_with_config_data_and_seed():
    chunks = [np.arange(600, dtype=np.int16).reshape(-1, 8)]
    base = {"generator": {"n_layer": 2}, "intent": "open", "seed": 0, "data": chunks_digest(chunks)}
    key = content_key(base)
    assert content_key(dict(reversed(list(base.items())))) == key
    assert content_key({**base, "generator": {"n_layer": 3}}) != key
    assert content_key({**base, "seed": 1}) != key
    changed = [chunks[0].copy()]
    changed[0][3, 2] += 1
    assert content_key({**base, "data": chunks_digest(changed)}) != key
    assert chunks_digest([chunks[0][:40], chunks[0][40:]]) != chunks_digest(chunks)


def test_put_then_get(tmp_path):
    store = GeneratorStore(tmp_path)
    assert store.get("k") is None
    folder = store.put("k", {"intent": "open"}, lambda d: (d / "w.bin").write_bytes(b"x"))
    assert store.get("k") == folder and (folder / "w.bin").read_bytes() == b"x"
    assert [p.name for p in tmp_path.iterdir()] == ["k"]


def test_a_failed_write_leaves_nothing(tmp_path):
    store = GeneratorStore(tmp_path)

    def crash(directory):
        (directory / "half.bin").write_bytes(b"partial")
        raise RuntimeError("killed")

    with pytest.raises(RuntimeError):
        store.put("k", {}, crash)
    assert store.get("k") is None and list(tmp_path.iterdir()) == []


def test_losing_a_race_keeps_the_first_entry(tmp_path):
    store = GeneratorStore(tmp_path)
    store.put("k", {"who": "first"}, lambda d: (d / "w").write_text("1"))
    store.put("k", {"who": "second"}, lambda d: (d / "w").write_text("2"))
    assert (store.get("k") / "w").read_text() == "1"
    assert [p.name for p in tmp_path.iterdir()] == ["k"]
