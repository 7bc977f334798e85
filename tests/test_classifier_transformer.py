"""The transformer classifier: its network, validation split, early stopping and batching."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch.nn import functional as F

from chatemg.classifiers import transformer, validation_split
from chatemg.classifiers.transformer import IntentTransformer, scale_tensor

from builders import load_benchmark, make_windows, tiny_transformer

pytestmark = pytest.mark.usefixtures("one_thread")


def test_network_shapes_and_attention_sees_the_whole_window():
    torch.manual_seed(0)
    net = IntentTransformer(
        length=20, d_model=16, n_heads=4, ffn_hidden=32, mlp_hidden=32, dropout=0
    )
    x = torch.rand(3, 20, 8)
    assert net(x).shape == (3, 3)
    h = net.embed(x) + net.position
    later = h.clone()
    later[:, -1] += torch.randn(16)  # change only the last step
    first_step = lambda inputs: net.block(inputs)[:, 0]  # noqa: E731
    assert not torch.allclose(first_step(h), first_step(later))  # not causal
    np.testing.assert_allclose(scale_tensor(torch.tensor([0, 999])).numpy(), [-1.0, 1.0])


def test_validation_split_is_stratified_contiguous_and_seeded():
    y = np.repeat([0, 1, 2, 0], [50, 30, 20, 10])
    train, val = validation_split(y, 0.2, seed=0)
    assert np.intersect1d(train, val).size == 0
    assert np.array_equal(np.sort(np.concatenate([train, val])), np.arange(y.size))
    assert np.bincount(y[val]).tolist() == [12, 6, 4]  # 20% of each intent
    for k in range(3):  # one contiguous run of each intent's windows
        positions = np.searchsorted(np.flatnonzero(y == k), val[y[val] == k])
        assert np.all(np.diff(positions) == 1)
    assert np.array_equal(validation_split(y, 0.2, seed=0)[1], val)
    assert not np.array_equal(validation_split(y, 0.2, seed=1)[1], val)
    _, random_val = validation_split(y, 0.2, seed=0, mode="random")
    assert np.bincount(y[random_val]).tolist() == [12, 6, 4]
    assert validation_split(y, 0.0, seed=0)[1].size == 0
    assert validation_split(np.array([0, 1, 1]), 0.2, seed=0)[1].tolist() in ([1], [2])
    with pytest.raises(ValueError, match="'blocks' or 'random'"):
        validation_split(y, 0.2, seed=0, mode="by-chance")


def test_validation_comes_from_the_classifiers_own_training_data(monkeypatch):
    seen = []

    def recording_split(y, *args):
        seen.append(y.copy())
        return validation_split(y, *args)

    monkeypatch.setattr(transformer, "validation_split", recording_split)
    x, y = make_windows(80, seed=0)
    classifier = tiny_transformer(max_epochs=2, adapt_max_epochs=2).pretrain(x, y)
    xs, ys = make_windows(40, seed=1)
    classifier.adapt(xs, ys)
    assert len(seen) == 2
    np.testing.assert_array_equal(seen[0], y)
    np.testing.assert_array_equal(seen[1], ys)
    assert (classifier.result_.n_train, classifier.result_.n_val) == (32, 8)


def test_early_stopping_stops_and_keeps_the_best_weights():
    x, _ = make_windows(120, seed=0)
    y = np.random.default_rng(7).integers(0, 3, 120)  # noise labels: validation loss soon rises
    classifier = tiny_transformer(max_epochs=300, patience=2, lr=3e-3).fit(x, y)
    result = classifier.result_
    assert result.epochs < 30 and len(result.val_losses) == result.epochs
    assert result.best_val_loss == pytest.approx(min(result.val_losses))
    assert np.argmin(result.val_losses) < result.epochs - 1  # stopped past the best epoch
    _, val = validation_split(y, 0.2, 0)
    with torch.no_grad():
        logits = classifier.network_(scale_tensor(torch.from_numpy(x[val])))
    restored = F.cross_entropy(logits, torch.from_numpy(y[val])).item()
    assert restored == pytest.approx(result.best_val_loss, rel=1e-4)


def test_without_validation_it_trains_every_epoch():
    x, y = make_windows(40, seed=0)
    classifier = tiny_transformer(val_fraction=0.0, max_epochs=3).fit(x, y)
    assert classifier.result_.epochs == 3 and classifier.result_.best_val_loss is None


def test_prediction_in_batches_and_a_quiet_run(capfd):
    x, y = make_windows(50, length=24, seed=0)
    classifier = tiny_transformer(max_epochs=2).fit(x, y)
    assert capfd.readouterr() == ("", "")  # no progress bar, no Lightning chatter
    assert not classifier.network_.training
    whole = classifier.predict_proba(x)
    classifier.predict_batch_size = 7
    np.testing.assert_allclose(classifier.predict_proba(x), whole, atol=1e-6)


@pytest.mark.parametrize("hs", [8, 4, 16])
def test_padded_heads_give_the_attention_of_the_narrow_ones(hs):
    """Outputs and gradients of :func:`transformer.attend_padded` against plain attention on
    the heads as they are (16 numbers: not padded at all), in float64: only the kernel's
    order of summation differs, while a padding that leaked into the result (the padded
    width's default scale, a column left on) would show far above 1e-10."""
    gen = torch.Generator().manual_seed(0)
    base = torch.randn(3, 4, 20, 3 * hs, generator=gen, dtype=torch.float64) * 2
    grads = []
    for attend in (transformer.attend_padded, F.scaled_dot_product_attention):
        x = base.clone().requires_grad_()
        q, k, v = x.split(hs, dim=-1)
        y = attend(q, k, v)
        y.square().sum().backward()
        grads.append((y.detach(), x.grad))
    (y_padded, g_padded), (y_plain, g_plain) = grads
    assert y_padded.shape == y_plain.shape == (3, 4, 20, hs)
    torch.testing.assert_close(y_padded, y_plain, rtol=0, atol=1e-10)
    torch.testing.assert_close(g_padded, g_plain, rtol=0, atol=1e-10)


def test_the_training_benchmark_trains_both_ways_to_the_same_accuracy():
    """benchmarks/transformer_training.py end to end at a tiny size: both head widths train
    and one seed's accuracies agree (exactly, here)."""
    argv = ["--seeds", "0", "--epochs", "1", "--windows", "40", "--stride", "64"]
    result = load_benchmark("transformer_training").main(argv)
    assert result["epochs"] == {"narrow": [1], "padded": [1]}
    assert result["max_abs_accuracy_difference"] <= 0.01
    assert set(result["seconds"]) == {"narrow", "padded"}
