"""The trivial generators on constructed windows: persistence holds, the random walk moves by
the pool's changes only, nearest returns pool continuations and never the query's own; all keep
the prompt, are seeded, and survive the store and the model registry."""

import numpy as np
import pytest
from mlflow.tracking import MlflowClient

from chatemg.generators.scoring.scores import step_change_floor
from chatemg.generators.trivial import Nearest, Persistence, RandomWalk
from chatemg.intents import Intent
from chatemg.protocol.windows import chunk_windows
from chatemg.tracking import artifact_root
from chatemg.zoo.registry import ModelRegistry
from chatemg.zoo.reuse import fit_or_load, load_entry
from chatemg.zoo.store import GeneratorStore

from builders import tracking_uri

LENGTH, PROMPT = 64, 40
UNIQUE = 777  # the queries' continuations hold it; no pool value comes near it


def pool(seed: int = 0) -> list[np.ndarray]:
    """Walks from 300 by six 8-channel change rows (three and their negatives: no drift, so
    every value stays far from 0, 999 and ``UNIQUE``)."""
    rng = np.random.default_rng(seed)
    half = rng.integers(-3, 4, size=(3, 8))
    rows = np.concatenate([half, -half])
    return [
        (300 + np.cumsum(rows[rng.integers(0, 6, size=n)], axis=0)).astype(np.int16)
        for n in (150, 200, 120)
    ]


def queries(chunks: list[np.ndarray]) -> np.ndarray:
    """Windows whose prompts are pool prompts and whose continuations are ``UNIQUE`` only."""
    x = chunk_windows(chunks, LENGTH, stride=25).copy()
    x[:, PROMPT:] = UNIQUE
    return x


def fitted(generator, chunks):
    generator.fit(chunks, seed=0)
    return generator


GENERATORS = [Persistence, RandomWalk, lambda: Nearest(k=3, stride=2)]
IDS = ["persistence", "random_walk", "nearest"]


@pytest.mark.parametrize("make", GENERATORS, ids=IDS)
def test_the_prompt_is_kept_and_the_continuation_never_read(make):
    chunks = pool()
    windows = queries(chunks)
    generator = fitted(make(), chunks)
    out = generator.complete(windows, PROMPT, seed=1)
    assert out.shape == windows.shape and out.dtype == np.int16
    np.testing.assert_array_equal(out[:, :PROMPT], windows[:, :PROMPT])
    assert not generator.reads_continuation
    other_tail = windows.copy()
    other_tail[:, PROMPT:] = 5
    np.testing.assert_array_equal(generator.complete(other_tail, PROMPT, seed=1), out)
    assert not (out[:, PROMPT:] == UNIQUE).any()


@pytest.mark.parametrize("make", GENERATORS, ids=IDS)
def test_same_seed_same_output(make):
    chunks = pool()
    generator = fitted(make(), chunks)
    windows = np.repeat(queries(chunks), 4, axis=0)
    out = generator.complete(windows, PROMPT, seed=2)
    np.testing.assert_array_equal(generator.complete(windows, PROMPT, seed=2), out)
    if not isinstance(generator, Persistence):  # the two that draw differ with the seed
        assert not np.array_equal(generator.complete(windows, PROMPT, seed=3), out)


def test_persistence_holds_each_channels_last_prompt_value():
    windows = queries(pool())
    out = fitted(Persistence(), pool()).complete(windows, PROMPT, seed=0)
    assert (out[:, PROMPT:] == windows[:, PROMPT - 1 : PROMPT]).all()
    assert len(np.unique(windows[:, PROMPT - 1], axis=0)) > 1  # not one value for all


def test_every_random_walk_step_is_a_change_row_of_the_pool():
    chunks = pool()
    allowed = {tuple(r) for c in chunks for r in np.diff(c.astype(int), axis=0)}
    out = fitted(RandomWalk(), chunks).complete(np.repeat(queries(chunks), 3, 0), PROMPT, 0)
    steps = np.diff(out[:, PROMPT - 1 :].astype(int), axis=1).reshape(-1, 8)
    assert {tuple(r) for r in steps} <= allowed  # nothing clips near 300
    assert len({tuple(r) for r in steps}) == len(allowed)  # and every one of them is drawn


@pytest.mark.parametrize(("step", "start", "bound"), [(5, 990, 999), (-5, 9, 0)])
def test_the_random_walk_is_clipped_to_the_envelope(step, start, bound):
    ramp = np.tile((500 + step * np.arange(80))[:, None], (1, 8)).astype(np.int16)
    windows = np.full((2, LENGTH, 8), start, dtype=np.int16)
    out = fitted(RandomWalk(), [ramp]).complete(windows, PROMPT, seed=0)
    assert out.min() >= 0 and out.max() <= 999
    assert (out[:, PROMPT + 1 :] == bound).all()  # the second step reaches it and stays


def test_the_random_walks_nll_is_the_step_change_floor_of_its_pool():
    chunks = pool()
    windows = chunk_windows(pool(seed=1), LENGTH + 1, stride=LENGTH)
    nll = fitted(RandomWalk(), chunks).nll(windows)
    assert nll == step_change_floor(chunks).nll(windows)
    assert nll != step_change_floor(pool(seed=1)).nll(windows)  # fitted on its pool, not these


def test_nearest_continues_with_one_of_the_k_closest_pool_windows():
    chunks = pool()
    library = chunk_windows(chunks, LENGTH, stride=2).astype(int)
    windows = queries(chunks)
    out = fitted(Nearest(k=3, stride=2), chunks).complete(np.repeat(windows, 40, 0), PROMPT, 0)
    gaps = windows[:, None, :PROMPT].astype(int) - library[None, :, :PROMPT]
    distances = (gaps**2).sum(axis=(2, 3))
    for i, completions in enumerate(out.reshape(len(windows), 40, LENGTH, 8)):
        closest = library[np.argsort(distances[i], kind="stable")[:3], PROMPT:]
        drawn = {tuple(c[PROMPT:].ravel()) for c in completions}
        assert drawn == {tuple(c.ravel()) for c in closest}  # 40 draws reach all three
    k1 = fitted(Nearest(k=1, stride=25), chunks).complete(windows, PROMPT, seed=0)
    own = chunk_windows(chunks, LENGTH, stride=25)  # each prompt's own window is in the library
    np.testing.assert_array_equal(k1[:, PROMPT:], own[:, PROMPT:])


CONFIGS = {
    "random_walk": (RandomWalk, {"_target_": "chatemg.generators.trivial.RandomWalk"}),
    "nearest": (
        lambda: Nearest(k=3, stride=2),
        {"_target_": "chatemg.generators.trivial.Nearest", "k": 3, "stride": 2},
    ),
}


@pytest.mark.parametrize("name", CONFIGS)
def test_fit_store_load_gives_the_same_completions(name, tmp_path):
    make, config = CONFIGS[name]
    chunks, windows = pool(), np.repeat(queries(pool()), 2, axis=0)
    store = GeneratorStore(tmp_path / "store")
    trained = make()
    assert not fit_or_load(trained, chunks, Intent.OPEN, 0, store, {"config": config})
    loaded = make()
    assert fit_or_load(loaded, chunks, Intent.OPEN, 0, store)
    expected = trained.complete(windows, PROMPT, seed=4)
    np.testing.assert_array_equal(loaded.complete(windows, PROMPT, seed=4), expected)
    (folder,) = [p for p in (tmp_path / "store").iterdir() if not p.name.startswith(".")]
    rebuilt = load_entry(folder)  # from the config in meta.json, as chatemg-adapt does
    np.testing.assert_array_equal(rebuilt.complete(windows, PROMPT, seed=4), expected)


@pytest.mark.parametrize("name", CONFIGS)
def test_registered_and_fetched_elsewhere_gives_the_same_completions(name, tmp_path):
    make, config = CONFIGS[name]
    uri = tracking_uri(tmp_path)
    client = MlflowClient(tracking_uri=uri)
    experiment = client.create_experiment("trivial", artifact_location=artifact_root(uri))
    run = client.create_run(experiment).info.run_id
    chunks, windows = pool(), queries(pool())
    registry = ModelRegistry(uri, run, "constructed", name)
    provenance = {"config": config, "scenario": "condition"}
    trained = make()
    fit_or_load(trained, chunks, Intent.OPEN, 0, GeneratorStore(tmp_path / "a"), provenance,
                remote=registry)  # fmt: skip
    (version,) = client.search_model_versions("name = 'chatemg-generator-constructed-open'")
    elsewhere = make()
    fetcher = ModelRegistry(uri)  # fetch only, into an empty store
    assert fit_or_load(elsewhere, chunks, Intent.OPEN, 0, GeneratorStore(tmp_path / "b"),
                       remote=fetcher)  # fmt: skip
    np.testing.assert_array_equal(
        elsewhere.complete(windows, PROMPT, seed=5), trained.complete(windows, PROMPT, seed=5)
    )
    assert version.tags["generator"] == name
