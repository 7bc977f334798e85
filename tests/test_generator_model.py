"""The ChatEMG network: shapes, causality of both branches, tying, init, presets."""

import math

import pytest
import torch

from chatemg.generators import PRESETS, ChatEMG, ChatEMGConfig, preset

from builders import peaked


@pytest.fixture
def model() -> ChatEMG:
    torch.manual_seed(0)
    return peaked(ChatEMG(preset("chatemg_tiny")))


def test_forward_gives_next_value_logits_at_every_step_and_the_mean_loss(model):
    idx = torch.randint(0, 1000, (2, 10, 8))
    logits, loss = model(idx)
    assert logits.shape == (2, 10, 1000) and loss is None
    targets = torch.randint(0, 1000, (2, 10))
    logits, loss = model(idx, targets)
    expected = torch.nn.functional.cross_entropy(logits.reshape(20, 1000), targets.reshape(20))
    torch.testing.assert_close(loss, expected)
    torch.testing.assert_close(model.next_logits(idx), logits[:, -1])


def test_untrained_loss_is_that_of_a_uniform_guess():
    torch.manual_seed(0)
    fresh = ChatEMG(preset("chatemg_tiny"))
    _, loss = fresh(torch.randint(0, 1000, (2, 16, 8)), torch.randint(0, 1000, (2, 16)))
    assert loss.item() == pytest.approx(math.log(1000), abs=0.05)


@pytest.mark.parametrize("channel", [0, 3, 7])
def test_a_future_change_in_any_channel_never_reaches_earlier_logits(model, channel):
    idx = torch.randint(0, 1000, (2, 12, 8))
    changed = idx.clone()
    changed[:, 6, channel] = (changed[:, 6, channel] + 500) % 1000
    before, after = model(idx)[0], model(changed)[0]
    torch.testing.assert_close(before[:, :6], after[:, :6], rtol=0, atol=1e-6)
    assert (before[:, 6:] - after[:, 6:]).abs().amax() > 1e-2  # the change does reach step 6


def test_the_lm_head_is_tied_to_the_self_branch_embedding(model):
    assert model.lm_head.weight is model.wte.weight
    unique = {id(p): p.numel() for _, p in model.named_parameters(remove_duplicate=False)}
    assert model.num_params() == sum(unique.values())


def test_weight_decay_only_on_matrices_each_parameter_once(model):
    decay, no_decay = model.param_groups(weight_decay=0.1)
    assert decay["weight_decay"] == 0.1 and no_decay["weight_decay"] == 0.0
    assert all(p.dim() >= 2 for p in decay["params"])
    assert all(p.dim() < 2 for p in no_decay["params"])
    grouped = [id(p) for p in decay["params"] + no_decay["params"]]
    assert sorted(grouped) == sorted(id(p) for p in model.parameters())


def test_residual_projections_start_smaller():
    torch.manual_seed(0)
    net = ChatEMG(ChatEMGConfig(n_layer=8, n_head=2, n_embd=32, block_size=16))
    proj = net.self_branch.h[0].mlp.c_proj.weight.std().item()
    fc = net.self_branch.h[0].mlp.c_fc.weight.std().item()
    assert proj == pytest.approx(0.02 / math.sqrt(16), rel=0.1)
    assert fc == pytest.approx(0.02, rel=0.1)


def test_mlp3_head_is_three_layers_ending_in_the_tied_lm_head():
    net = ChatEMG(preset("chatemg_tiny", head="mlp3"))
    linears = [m for m in net.head if isinstance(m, torch.nn.Linear)]
    assert [(m.in_features, m.out_features) for m in linears] == [(32, 16), (16, 16)]
    assert net.lm_head.weight is net.wte.weight
    assert net(torch.randint(0, 1000, (1, 5, 8)))[0].shape == (1, 5, 1000)


def test_presets_sizes():
    with torch.device("meta"):
        counts = {name: ChatEMG(config).num_params() for name, config in PRESETS.items()}
    assert counts["chatemg_paper"] == pytest.approx(21.5e6, rel=0.01)  # docs/method.md section 3
    assert 0.5e6 <= counts["chatemg"] <= 1.1e6
    paper = PRESETS["chatemg_paper"]
    assert (paper.n_layer, paper.n_head, paper.n_embd, paper.dropout) == (12, 8, 256, 0.2)
    assert preset("chatemg", dropout=0.0).dropout == 0.0


def test_bad_configs_and_inputs_are_refused(model):
    with pytest.raises(ValueError, match="multiple of n_head"):
        ChatEMGConfig(n_embd=30, n_head=4)
    with pytest.raises(ValueError, match="head must be"):
        ChatEMGConfig(head="mlp2")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="unknown ChatEMG preset"):
        preset("gpt2")
    with pytest.raises(ValueError, match="idx must be"):
        model(torch.zeros((1, 65, 8), dtype=torch.long))  # longer than block_size 64
    with pytest.raises(ValueError, match="idx must be"):
        model(torch.zeros((1, 5, 7), dtype=torch.long))


def test_attention_dropout_defaults_to_dropout_and_the_cpu_preset_turns_it_off():
    assert PRESETS["chatemg_paper"].attn_dropout is None
    assert PRESETS["chatemg_paper"].attention_dropout == 0.2  # the reference's, cheap on CUDA
    fast = PRESETS["chatemg"]
    assert (fast.dropout, fast.attention_dropout) == (0.2, 0.0)  # CPU SDPA: dropout is slow
    assert preset("chatemg_tiny", dropout=0.3).attention_dropout == 0.3
    with pytest.raises(ValueError, match="attn_dropout"):
        ChatEMGConfig(attn_dropout=1.0)


@pytest.mark.parametrize(("attn_dropout", "expected"), [(None, 0.3), (0.1, 0.1), (0.0, 0.0)])
def test_attention_dropout_reaches_sdpa_in_training_only(monkeypatch, attn_dropout, expected):
    seen = []
    sdpa = torch.nn.functional.scaled_dot_product_attention

    def spy(*args, dropout_p=0.0, **kwargs):
        seen.append(dropout_p)
        return sdpa(*args, dropout_p=dropout_p, **kwargs)

    monkeypatch.setattr(torch.nn.functional, "scaled_dot_product_attention", spy)
    net = ChatEMG(preset("chatemg_tiny", dropout=0.3, attn_dropout=attn_dropout))
    assert {m.p for m in net.modules() if isinstance(m, torch.nn.Dropout)} == {0.3}
    idx = torch.randint(0, 1000, (1, 5, 8))
    net.train()(idx)
    assert seen == [expected] * 4  # 2 branches x 2 blocks
    seen.clear()
    net.eval()(idx)
    assert seen == [0.0] * 4


def test_the_intent_embedding_changes_the_logits_and_folds_into_a_plain_model():
    torch.manual_seed(0)
    conditioned = peaked(ChatEMG(preset("chatemg_tiny", n_intents=3)))
    idx = torch.randint(0, 1000, (2, 12, 8))
    relax, _ = conditioned(idx, intent=torch.tensor([0, 0]))
    close, _ = conditioned(idx, intent=torch.tensor([2, 2]))
    assert not torch.allclose(relax, close, atol=1e-3)
    plain = conditioned.for_intent(2)
    assert plain.config.n_intents == 0 and not hasattr(plain, "wie")
    torch.testing.assert_close(plain(idx)[0], close)
    with pytest.raises(ValueError, match="needs the intent of each sequence"):
        conditioned(idx)
    with pytest.raises(ValueError, match="needs an intent-conditioned model"):
        plain.for_intent(0)
