"""The copula that draws a step's channels jointly (chatemg.generators.coupling)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hydra.utils import instantiate

from chatemg.config import group_option
from chatemg.generators import sample
from chatemg.generators.chatemg import ChatEMGGenerator
from chatemg.generators.conditioned import ConditionedChatEMGGenerator
from chatemg.generators.coupling import CoupledDraw, change_correlation, fit_coupling
from chatemg.generators.decoding.draws import CategoricalDraw
from chatemg.generators.networks.model import preset
from chatemg.generators.networks.recipe import TrainConfig
from chatemg.generators.scoring.fidelity import continuation_fidelity
from chatemg.intents import Intent
from chatemg.zoo.reuse import fit_or_load, reuse_key
from chatemg.zoo.store import GeneratorStore

from builders import load_benchmark

pytestmark = pytest.mark.usefixtures("one_torch_thread_per_module")

P, LENGTH = 6, 40


def heavy_tailed_chunks(n: int, length: int = 400, seed: int = 0) -> list[np.ndarray]:
    """Random walks whose changes share a rare Laplace burst (3 % of steps) and have integer
    noise of their own: Pearson correlation of changes about 0.45, carried by the bursts."""
    rng = np.random.default_rng(seed)
    chunks = []
    for _ in range(n):
        shared = rng.laplace(scale=2.0, size=(length, 1)) * (rng.random((length, 1)) < 0.03)
        own = rng.integers(-2, 3, size=(length, 8))
        walk = 500 + np.cumsum(np.round(3 * shared) + own, axis=0)
        chunks.append(np.clip(walk, 0, 999).astype(np.int16))
    return chunks


def off_diagonal(matrix: np.ndarray) -> np.ndarray:
    return matrix[~np.eye(len(matrix), dtype=bool)]


def test_change_correlation_matches_numpy_on_one_chunk_and_ignores_a_flat_channel():
    chunk = heavy_tailed_chunks(1)[0].astype(np.int64)
    chunk[:, 3] = 7  # a channel that never moves
    found = change_correlation([chunk])
    expected = np.corrcoef(np.diff(chunk[:, [0, 1, 2]], axis=0).T)
    np.testing.assert_allclose(found[:3, :3], expected, atol=1e-12)
    assert found[3, 3] == 1.0 and not off_diagonal(found)[np.isnan(off_diagonal(found))].size
    assert np.all(found[3, [0, 1, 2, 4]] == 0.0)


def test_norta_passes_on_the_pools_correlation_where_the_normal_scores_fall_short():
    """Sent through the pool's own marginals, the fitted normal correlation gives back the
    pool's Pearson correlation of changes (within Monte Carlo error); the normal correlation
    itself is larger, because the tails carry the co-movement."""
    chunks = heavy_tailed_chunks(6)
    target = change_correlation(chunks)
    fitted = fit_coupling(chunks, seed=0)
    np.testing.assert_array_equal(fitted, fit_coupling(chunks, seed=0))  # seeded
    assert np.all(np.linalg.eigvalsh(fitted) > 0) and np.allclose(np.diag(fitted), 1)
    assert off_diagonal(fitted).mean() > off_diagonal(target).mean() + 0.05
    changes = np.sort(np.concatenate([np.diff(c.astype(float), axis=0) for c in chunks]), axis=0)
    z = np.random.default_rng(5).standard_normal((50_000, 8)) @ np.linalg.cholesky(fitted).T
    u = 0.5 * (1 + torch.erf(torch.from_numpy(z) / np.sqrt(2))).numpy()
    made = np.take_along_axis(changes, (u * len(changes)).astype(int).clip(max=len(changes) - 1), 0)
    np.testing.assert_allclose(off_diagonal(np.corrcoef(made.T)), off_diagonal(target), atol=0.03)


def test_the_coupled_draw_makes_correlated_uniforms_and_the_identity_independent_ones():
    correlation = torch.full((8, 8), 0.6, dtype=torch.float64).fill_diagonal_(1.0)
    u = CoupledDraw(correlation=correlation).noise(
        400, 50, 8, torch.Generator().manual_seed(0), torch.device("cpu")
    )
    assert u.shape == (400, 50, 8) and float(u.min()) >= 0 and float(u.max()) < 1
    flat = u.reshape(-1, 8).double()
    assert abs(float(flat.mean()) - 0.5) < 0.01 and abs(float(flat.var()) - 1 / 12) < 0.002
    rank = np.corrcoef(flat.T.numpy())
    assert 0.55 < off_diagonal(rank).mean() < 0.62  # Spearman of a normal 0.6: 0.582
    alone = CoupledDraw().noise(400, 50, 8, torch.Generator().manual_seed(0), torch.device("cpu"))
    assert abs(off_diagonal(np.corrcoef(alone.reshape(-1, 8).T.numpy())).mean()) < 0.01
    with pytest.raises(ValueError, match="8 channels cannot draw for 4"):
        CoupledDraw().noise(2, 3, 4, None, torch.device("cpu"))


def tiny_coupled(coupling: bool = True) -> ChatEMGGenerator:
    recipe = dict(
        max_steps=4, batch_size=8, warmup_steps=1, val_every_steps=2, val_batches=2,
        progress_bar=False, lr=3e-3,
    )  # fmt: skip
    model = preset("chatemg_tiny", n_layer=1, block_size=LENGTH, step_prior=True)
    return ChatEMGGenerator(
        model=model, train=TrainConfig(**recipe), coupling=coupling, temperature=1.0
    )


def test_a_coupled_generator_correlates_its_changes_stores_and_reloads(tmp_path):
    chunks = heavy_tailed_chunks(4)
    real = np.stack([c[:LENGTH] for c in heavy_tailed_chunks(8, seed=9)])
    store = GeneratorStore(tmp_path)
    coupled = tiny_coupled()
    assert fit_or_load(coupled, chunks, Intent.OPEN, 0, store) is False
    plain = tiny_coupled(coupling=False)
    plain.network = coupled.network  # the same network: only the draw differs
    found = {}
    for name, generator in (("coupled", coupled), ("plain", plain)):
        out = generator.complete_grouped(real, P, seed=0, n_per_window=4)
        fidelity = continuation_fidelity(real, out.reshape(8, 4, LENGTH, 8), P)
        found[name] = fidelity["cross_corr_changes"]
    assert fidelity["cross_corr_changes_real"] > 0.3
    assert abs(found["plain"]) < 0.05, found  # each channel alone: 0 by construction
    assert found["coupled"] > 0.1, found  # 0.13 measured: the copula's doing
    reloaded = tiny_coupled()
    assert fit_or_load(reloaded, chunks, Intent.OPEN, 0, store) is True
    np.testing.assert_array_equal(reloaded.correlation, coupled.correlation)
    np.testing.assert_array_equal(
        reloaded.complete(real, P, seed=3), coupled.complete(real, P, seed=3)
    )
    # the coupling is part of the key; the plain model keeps the key it always had
    assert reuse_key(plain, chunks, Intent.OPEN, 0) != reuse_key(coupled, chunks, Intent.OPEN, 0)
    assert "coupling" not in plain.settings() and coupled.settings()["coupling"] is True


def test_a_coupled_folder_without_its_copula_is_refused(tmp_path):
    coupled = tiny_coupled()
    coupled.fit(heavy_tailed_chunks(2), seed=0)
    coupled.save(tmp_path)
    (tmp_path / "coupling.npy").unlink()
    with pytest.raises(ValueError, match=r"coupling\.npy: a coupled ChatEMG's folder lacks"):
        tiny_coupled().load(tmp_path)


def test_the_cached_and_reference_samplers_draw_the_same_coupled_tokens():
    generator = tiny_coupled()
    generator.fit(heavy_tailed_chunks(2), seed=0)
    draw = generator._draw()
    assert isinstance(draw, CoupledDraw) and isinstance(draw, CategoricalDraw)
    prompts = torch.from_numpy(heavy_tailed_chunks(2, seed=3)[0][None, :P].astype(np.int64))
    args = (generator.network, prompts, 12, draw)
    cached = sample(*args, generator=torch.Generator().manual_seed(2), n_per_prompt=3)
    naive = sample(*args, cached=False, generator=torch.Generator().manual_seed(2), n_per_prompt=3)
    assert torch.equal(cached, naive)


def test_the_joint_preset_is_chatemgs_network_with_the_copula_at_temperature_one():
    joint = instantiate(group_option("generator", "chatemg_joint"))
    cpu = instantiate(group_option("generator", "chatemg"))
    assert joint.model == cpu.model and joint.train == cpu.train
    assert joint.coupling is True and not cpu.coupling
    assert joint.temperature == 1.0 and cpu.temperature == 0.8
    with pytest.raises(ValueError, match="copula is fitted on one intent's chunks"):
        ConditionedChatEMGGenerator(coupling=True)


def test_the_fit_benchmark_keeps_each_windows_marginals_and_couples_them():
    bench = load_benchmark("coupling_fit")
    rng = np.random.default_rng(0)
    changes = rng.integers(-5, 6, size=(3, 60, 8)).astype(float)
    coupled = bench.through_marginals(np.full((8, 8), 0.9) + 0.1 * np.eye(8), changes, rng)
    for window, made in zip(changes, coupled, strict=True):
        for k in range(8):
            assert set(made[:, k]) <= set(window[:, k])  # the window's own values, no others
    alone = bench.through_marginals(np.eye(8), changes, rng)
    assert bench.cross_corr(coupled, 10) > 0.6 and abs(bench.cross_corr(alone, 10)) < 0.1
    scores = bench.normal_scores(changes[0], rng)
    assert np.allclose(np.sort(scores[:, 0]), np.sort(scores[:, 1]))  # ranks: one set per channel
    lower = changes[0][:, None, 0] < changes[0][None, :, 0]  # a smaller change, a lower score
    assert np.all((scores[:, None, 0] < scores[None, :, 0])[lower])
