"""The reuse store: keys follow config and data, entries appear whole or not at all."""

import subprocess
import sys

import numpy as np
import pytest

from chatemg.zoo.store import GeneratorStore, StoreBusy, chunks_digest, content_key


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

    with pytest.raises(RuntimeError, match="killed"):
        store.put("k", {}, crash)
    assert store.get("k") is None and list(tmp_path.iterdir()) == []


def test_a_second_put_of_a_key_keeps_the_first_entry(tmp_path):
    store = GeneratorStore(tmp_path)
    store.put("k", {"who": "first"}, lambda d: (d / "w").write_text("1"))
    store.put("k", {"who": "second"}, lambda d: (d / "w").write_text("2"))
    assert (store.get("k") / "w").read_text() == "1"
    assert [p.name for p in tmp_path.iterdir()] == ["k"]


# Two real processes ask for the same model at once: whoever holds the lock "trains" it (a
# second of work, counted), the other waits and finds it stored. Both print when they held
# the lock and whether they trained.
TRAIN_ONCE = """
import sys, time
from chatemg.zoo.store import GeneratorStore
store = GeneratorStore(sys.argv[1])
with store.training_lock("k"):
    entered = time.monotonic()
    trained = store.get("k") is None
    if trained:
        time.sleep(1.0)
        store.put("k", {"by": sys.argv[2]}, lambda d: (d / "w").write_text(sys.argv[2]))
    left = time.monotonic()
print(entered, left, int(trained))
"""


@pytest.mark.slow
def test_the_training_lock_lets_one_process_of_two_train_a_model(tmp_path):
    children = [
        subprocess.Popen(
            [sys.executable, "-c", TRAIN_ONCE, str(tmp_path), name],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for name in ("a", "b")
    ]
    results = []
    for child in children:
        out, err = child.communicate(timeout=120)
        assert child.returncode == 0, err
        entered, left, trained = out.split()
        results.append((float(entered), float(left), int(trained)))
    assert sum(trained for _, _, trained in results) == 1  # trained once, counted
    (first, second) = sorted(results)
    assert first[1] <= second[0]  # the lock was held by one process at a time
    assert GeneratorStore(tmp_path).get("k") is not None


def test_a_torn_stored_window_file_is_made_again(tmp_path):
    store = GeneratorStore(tmp_path)
    made = []

    def make() -> np.ndarray:
        made.append(1)
        return np.arange(16, dtype=np.int16).reshape(2, 8)

    first = store.windows("w", make)
    path = tmp_path / "windows" / "w.npy"
    path.write_bytes(path.read_bytes()[:20])  # killed mid-write by another tool
    np.testing.assert_array_equal(store.windows("w", make), first)
    assert len(made) == 2
    np.testing.assert_array_equal(store.windows("w", make), first)
    assert len(made) == 2  # a whole file is read back, not made again


def test_a_store_that_does_not_wait_says_busy_and_reads_whole_files_without_the_lock(tmp_path):
    store, other_job = GeneratorStore(tmp_path), GeneratorStore(tmp_path)
    made = []

    def make() -> np.ndarray:
        made.append(1)
        return np.ones((2, 8), dtype=np.int16)

    with other_job.training_lock("windows-w"):  # another job is making these windows
        with pytest.raises(StoreBusy, match="another job is making 'windows-w'"):
            store.without_waiting().windows("w", make)
        assert made == []  # nothing was done before saying so
    store.windows("w", make)
    with other_job.training_lock("windows-w"):
        np.testing.assert_array_equal(store.without_waiting().windows("w", make), make())
    assert len(made) == 2  # the stored file was read, not made again
