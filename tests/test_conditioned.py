"""The intent-conditioned ChatEMG: trained on every intent at once, stored once, adapted with.

One network with an intent embedding (``generator=chatemg_conditioned``) replaces the three
per-intent models: its training batches carry the intent, the benchmark fits and stores it
once per fold, each intent's generator is a view of it, and chatemg-adapt loads it from the
store like per-intent models. Tiny preset, a few training steps: seconds per test.
"""

import json

import numpy as np
import pytest
import torch
from hydra.utils import instantiate
from mlflow.tracking import MlflowClient

from chatemg.bench.methods import SyntheticMethod, fit_generators
from chatemg.bench.spec import CellSpec, GeneratorSide
from chatemg.classifiers.linear import LDAClassifier
from chatemg.cli.adapt import classifier_config
from chatemg.cli.adapt import main as adapt_main
from chatemg.data.datasets import read_dataset
from chatemg.data.simulated import SimulatorConfig, simulate
from chatemg.generators import ChatEMGGenerator
from chatemg.generators.conditioned import ConditionedChatEMGGenerator
from chatemg.generators.decoding.draws import CategoricalDraw
from chatemg.generators.decoding.sampling import sample
from chatemg.generators.networks.model import ChatEMG, preset
from chatemg.generators.networks.recipe import IntentChunks, TrainConfig
from chatemg.generators.networks.training import ChunkWindows, GeneratorModule, train_generator
from chatemg.intents import INTENTS, Intent
from chatemg.protocol.dataset_scenarios import scenario_for
from chatemg.protocol.scenarios import make_folds
from chatemg.protocol.windows import WindowSpec
from chatemg.session.adapt import AdaptSettings, adapt
from chatemg.session.bundle import Bundle
from chatemg.tracking import artifact_root
from chatemg.zoo.registry import ModelRegistry, _load_pyfunc
from chatemg.zoo.reuse import load_entry, load_generators, served_intents
from chatemg.zoo.store import META, GeneratorStore

from builders import tracking_uri

WINDOW, PROMPT = WindowSpec(64, 8), 38
TRAIN = {
    "_target_": "chatemg.generators.networks.recipe.TrainConfig",
    "max_steps": 4, "batch_size": 4, "warmup_steps": 1, "val_every_steps": 2, "val_batches": 1,
    "rotations": 2, "progress_bar": False,
}  # fmt: skip
#: what a benchmark job stores beside the model, so that chatemg-adapt can rebuild it
CONFIG = {
    "_target_": "chatemg.generators.conditioned.ConditionedChatEMGGenerator",
    "_convert_": "all",
    "model": {
        "_target_": "chatemg.generators.networks.model.preset",
        "name": "chatemg_tiny", "n_intents": 3, "step_prior": True,
    },
    "train": TRAIN,
}  # fmt: skip


def tiny() -> ConditionedChatEMGGenerator:
    return instantiate(CONFIG)


def intent_chunks_of(seed: int = 0) -> IntentChunks:
    """Three intents' chunks, told apart by their level (relax lowest, close highest)."""
    rng = np.random.default_rng(seed)
    levels = {Intent.RELAX: (10, 30), Intent.OPEN: (200, 260), Intent.CLOSE: (400, 460)}
    return IntentChunks(
        {i: [rng.integers(*lv, size=(120, 8)).astype(np.int16) for _ in range(3)]
         for i, lv in levels.items()}
    )  # fmt: skip


pytestmark = pytest.mark.usefixtures("one_torch_thread_per_module")


@pytest.fixture(scope="module")
def recordings():
    return simulate(SimulatorConfig(n_subjects=2, recordings_per_condition=1))


@pytest.fixture(scope="module")
def fold(recordings):
    return make_folds(recordings, scenario_for("simulated", "condition"))[0]


def fit_fold(recordings, fold, store):
    """``fit_generators`` of the synthetic method for ``fold`` (it counts what it reused and
    trained)."""
    spec = CellSpec(SyntheticMethod, WINDOW, prompt_length=PROMPT, seed=3)
    side = GeneratorSide(tiny, store, config=CONFIG)
    return fit_generators(recordings.subset(fold.pool_ids), fold, spec, side)


@pytest.fixture(scope="module")
def fitted(recordings, fold, tmp_path_factory):
    """A fold's conditioned model, trained into a fresh store."""
    store = GeneratorStore(tmp_path_factory.mktemp("conditioned") / "store")
    made = fit_fold(recordings, fold, store)
    return store, made


def test_batches_carry_each_windows_intent_and_unlabelled_ones_stay_pairs():
    chunks = intent_chunks_of()
    labelled = ChunkWindows(chunks, length=9, stride=4, rotations=2, flip=False)
    x, y, intent = labelled.__getitems__(list(range(len(labelled))))
    assert x.shape == (len(labelled), 8, 8) and y.shape == (len(labelled), 8)
    levels = x[:, 0, 0]  # every window's intent is its chunk's: the level says which
    assert set(intent[levels < 100].tolist()) == {0} and set(intent[levels > 300].tolist()) == {2}
    plain = ChunkWindows(list(chunks), length=9, stride=4, rotations=2, flip=False)
    assert len(plain.__getitems__([0, 1])) == 2  # the unconditioned batches, as ever
    torch.testing.assert_close(plain.__getitems__([0, 5])[0], x[[0, 5]])


def test_training_passes_the_intent_to_the_model():
    chunks = intent_chunks_of()
    network = ChatEMG(preset("chatemg_tiny", block_size=8, n_intents=3))
    module = GeneratorModule(network, TrainConfig())
    batch = ChunkWindows(chunks, 9, 4, 2, False).__getitems__([0, 40, 80])
    module._loss(batch).backward()
    assert network.wie.weight.grad.abs().sum() > 0  # the intent embedding learns
    x, y, intent = batch
    swapped = module._loss((x, y, (intent + 1) % 3))
    assert not torch.isclose(swapped, module._loss(batch))
    with pytest.raises(ValueError, match="IntentChunks"):  # intents, or no intent model
        train_generator(network, list(chunks), TrainConfig(max_steps=1), seed=0)


def test_the_start_reads_the_pooled_chunks_of_every_intent():
    generator, chunks = tiny(), intent_chunks_of()
    groups = chunks.by_intent()
    started, pooled, relax = (generator._build() for _ in range(3))
    generator._start_from(started, chunks)
    generator._start_from(pooled, [c for group in groups.values() for c in group])
    generator._start_from(relax, groups[int(Intent.RELAX)])
    torch.testing.assert_close(started.step_logits, pooled.step_logits)
    assert not torch.allclose(started.step_logits, relax.step_logits)


@pytest.fixture(scope="module")
def trained() -> ConditionedChatEMGGenerator:
    generator = tiny()
    generator.fit(intent_chunks_of(), seed=0)
    return generator


def test_training_moves_the_intent_embedding(trained):
    torch.manual_seed(0)  # what fit started from
    assert not torch.equal(trained.network.wie.weight, trained._build().wie.weight)
    assert trained.training_result().steps > 0


def test_each_view_keeps_the_prompt_and_samples_as_the_folded_network(trained):
    real = np.random.default_rng(1).integers(0, 999, size=(2, WINDOW.length, 8))
    samples = {}
    for intent in INTENTS:
        view = trained.view(intent)
        assert view.model.n_intents == 0 and view.context_length() == WINDOW.length
        assert view.training_result() is trained.training_result()
        out = view.complete(real, PROMPT, seed=5)
        np.testing.assert_array_equal(out[:, :PROMPT], real[:, :PROMPT])
        expected = sample(
            trained.network.for_intent(int(intent)), torch.from_numpy(real[:, :PROMPT]),
            WINDOW.length, CategoricalDraw(view.temperature, view.top_k),
            generator=torch.Generator().manual_seed(5),
        )  # fmt: skip
        np.testing.assert_array_equal(out, expected.numpy())
        assert np.isfinite(view.nll(real))
        samples[intent] = out
    assert not np.array_equal(samples[Intent.OPEN], samples[Intent.CLOSE])  # the intent counts


def test_one_store_entry_serves_every_intent_and_a_second_fit_loads_it(recordings, fold, fitted):
    store, made = fitted
    assert (made.trained, made.reused) == (1, 0)
    (key,) = set(made.keys.values())  # one model's key for the three intents
    entries = [p for p in store.root.iterdir() if not p.name.startswith(".")]
    assert entries == [store.root / key]
    meta = json.loads((store.root / key / META).read_text())
    assert meta["intents"] == [i.label for i in INTENTS] and meta["config"] == CONFIG
    assert served_intents(store.root / key) == INTENTS
    assert list(made.curves) == ["relax-open-close"]  # the cell's result prefixes the fold

    again = fit_fold(recordings, fold, store)
    assert (again.trained, again.reused) == (0, 1)
    assert again.keys == made.keys
    real = np.random.default_rng(2).integers(0, 999, size=(1, WINDOW.length, 8))
    for intent in INTENTS:
        np.testing.assert_array_equal(
            again.generators[intent].complete(real, PROMPT, 0),
            made.generators[intent].complete(real, PROMPT, 0),
        )


def test_a_stored_conditioned_model_adapts_a_simulated_recording(recordings, fitted):
    store, made = fitted
    folder = store.get(made.keys[Intent.OPEN])
    generators = load_generators(dict.fromkeys(INTENTS, folder))
    recording = recordings[recordings.ids[-1]]
    settings = AdaptSettings("lda", n_synthetic=4, window=WINDOW, prompt_length=PROMPT)
    bundle = adapt(recording, generators, LDAClassifier, settings)
    assert bundle.summary["synthetic_windows"] == 4 * len(INTENTS)
    assert bundle.summary["support_windows"] > 0 and bundle.window_length == WINDOW.length


def test_chatemg_adapt_loads_a_conditioned_model_named_for_every_intent(
    recordings, fitted, tmp_path, capsys
):
    store, made = fitted
    key = made.keys[Intent.RELAX]
    keys = ",".join(f"{i.label}={key}" for i in INTENTS)
    args = [recordings.ids[-1], "--dataset", "simulated", "--generator-keys", keys,
            "--store", str(store.root), "--tracking-uri", tracking_uri(tmp_path),
            "--n-synthetic", "3", "--window-length", str(WINDOW.length),
            "--prompt-length", str(PROMPT), "--out", str(tmp_path / "bundle")]  # fmt: skip
    assert adapt_main(args) == 0, capsys.readouterr().err
    meta = json.loads((tmp_path / "bundle" / "bundle.json").read_text())
    assert meta["summary"]["synthetic_windows"] == 3 * len(INTENTS)
    assert set(meta["generators"]["keys"].values()) == {key}


def test_chatemg_adapt_trains_on_the_causal_envelope(recordings, fitted, tmp_path, capsys):
    """The bundle chatemg-adapt writes is the one adapt() makes from the recording's causal
    envelope (the one its stream delivers), not from the centred one its reader computes."""
    store, made = fitted
    key = made.keys[Intent.RELAX]
    keys = ",".join(f"{i.label}={key}" for i in INTENTS)
    rec_id = recordings.ids[-1]
    args = [rec_id, "--dataset", "simulated", "--generator-keys", keys,
            "--store", str(store.root), "--tracking-uri", tracking_uri(tmp_path),
            "--n-synthetic", "3", "--window-length", str(WINDOW.length),
            "--prompt-length", str(PROMPT), "--out", str(tmp_path / "bundle")]  # fmt: skip
    assert adapt_main(args) == 0, capsys.readouterr().err
    written = Bundle.load(tmp_path / "bundle")
    causal = read_dataset("simulated", causal=True)[rec_id]
    generators = load_generators(dict.fromkeys(INTENTS, store.get(key)))
    for generator in generators.values():  # as the command sets it
        if isinstance(generator, ChatEMGGenerator):
            generator.compile = "auto"
    settings = AdaptSettings("lda", n_synthetic=3, window=WindowSpec(WINDOW.length),
                             prompt_length=PROMPT)  # fmt: skip
    expected = adapt(causal, generators, lambda: instantiate(classifier_config("lda", 0)), settings)
    windows = np.stack([causal.envelope[s : s + WINDOW.length] for s in range(0, 3000, 150)])
    np.testing.assert_allclose(written.predict_proba(windows), expected.predict_proba(windows))


def test_the_registered_model_generates_the_intent_it_is_asked_for(fitted):
    store, made = fitted
    model = _load_pyfunc(str(store.get(made.keys[Intent.CLOSE])))
    prompts = np.random.default_rng(3).integers(0, 999, size=(2, PROMPT, 8))
    out = model.predict(prompts, {"intent": "close", "length": WINDOW.length, "seed": 4})
    expected = made.generators[Intent.CLOSE].generate(prompts, WINDOW.length, seed=4)
    np.testing.assert_array_equal(out, expected)
    with pytest.raises(ValueError, match="intent must be one of relax, open, close"):
        model.predict(prompts, {"length": WINDOW.length})


def test_registered_once_and_fetched_elsewhere_it_gives_every_intent(fitted, tmp_path):
    store, made = fitted
    key = made.keys[Intent.OPEN]
    uri = tracking_uri(tmp_path)
    client = MlflowClient(tracking_uri=uri)
    experiment = client.create_experiment("conditioned", artifact_location=artifact_root(uri))
    run = client.create_run(experiment).info.run_id
    folder = store.get(key)
    registry = ModelRegistry(uri, run, "simulated", "chatemg_conditioned")
    registry.publish(key, folder, load_entry(folder))
    (version,) = client.search_model_versions("name LIKE 'chatemg-generator-simulated-%'")
    assert version.name == "chatemg-generator-simulated-relax-open-close"
    assert version.tags["generator"] == "chatemg_conditioned"
    fetched = ModelRegistry(uri).fetch(key, GeneratorStore(tmp_path / "elsewhere"))
    generators = load_generators(dict.fromkeys(INTENTS, fetched))
    real = np.random.default_rng(4).integers(0, 999, size=(1, WINDOW.length, 8))
    for intent in INTENTS:
        np.testing.assert_array_equal(
            generators[intent].complete(real, PROMPT, 1),
            made.generators[intent].complete(real, PROMPT, 1),
        )
