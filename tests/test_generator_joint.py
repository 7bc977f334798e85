"""ChatEMG with the channels of a step drawn jointly (``model.joint_channels``): what the joint
head reads, the cached draw against the oracle, the correlation it learns, training, store and
reload, and the option's config."""

from dataclasses import replace

import numpy as np
import pytest
import torch
from hydra.utils import instantiate

from chatemg.config import group_option
from chatemg.generators import ChatEMG, preset, sample
from chatemg.generators.chatemg import ChatEMGGenerator
from chatemg.generators.decoding.draws import CategoricalDraw
from chatemg.generators.networks.channels import rotate_channels
from chatemg.generators.networks.recipe import TrainConfig
from chatemg.generators.networks.training import ChunkWindows
from chatemg.generators.scoring.fidelity import continuation_fidelity
from chatemg.generators.scoring.scores import step_change_log_probs
from chatemg.generators.variational import variational_preset
from chatemg.intents import Intent
from chatemg.zoo.reuse import fit_or_load, reuse_key
from chatemg.zoo.store import GeneratorStore

from builders import peaked

P, LENGTH = 6, 12  # a short prompt and completion: the oracle runs in a second
DRAW = CategoricalDraw()


pytestmark = pytest.mark.usefixtures("one_torch_thread_per_module")


def seeded(seed: int = 1) -> torch.Generator:
    return torch.Generator().manual_seed(seed)


def joint_model(**overrides) -> ChatEMG:
    """A peaked joint network (its joint table too), one layer, 24 positions."""
    config = dict(n_layer=1, block_size=LENGTH, joint_channels=True, joint_reach=6)
    return peaked(ChatEMG(preset("chatemg_tiny", **config | overrides)))


def correlated_chunks(n: int, length: int = 200, seed: int = 0) -> list[np.ndarray]:
    """Chunks whose channels share most of every step's change: +-3 for all channels, then
    -1, 0 or +1 each (the real changes correlate about 0.93 across channels)."""
    rng = np.random.default_rng(seed)
    chunks = []
    for _ in range(n):
        shared = rng.choice([-3, 3], size=(length, 1))
        own = rng.integers(-1, 2, size=(length, 8))
        walk = 400 + 30 * np.arange(8) + np.cumsum(shared + own, axis=0)
        chunks.append(np.clip(walk, 0, 999).astype(np.int16))
    return chunks


def test_the_joint_head_reads_only_the_channels_drawn_before_channel_0():
    model = joint_model().eval()
    gen = seeded(0)
    idx = torch.randint(300, 700, (2, 10, 8), generator=gen)
    following = (idx + torch.randint(-4, 5, idx.shape, generator=gen)).clamp(0, 999)
    drawn = torch.tensor([0, 1, 3, 7, 5, 2, 6, 4, 0, 7]).expand(2, -1)  # per position
    before = model(idx, following, drawn=drawn)[0]
    for j in range(8):
        moved = following.clone()
        moved[..., j] += 3
        after = model(idx, moved, drawn=drawn)[0]
        changed = (after - before).abs().amax(dim=(0, 2)) > 1e-4  # per position t
        # position j is read at t where it is among the last drawn[t] positions; position 0
        # (the target itself) never
        assert changed.tolist() == ((j >= 8 - drawn[0]) & (j > 0)).tolist(), j


def test_teacher_forcing_needs_the_whole_next_step_and_staggers_the_counts():
    model = joint_model()
    idx = torch.randint(0, 1000, (3, 10, 8))
    with pytest.raises(ValueError, match="whole next step"):
        model(idx, idx[..., 0])
    counts = model.teacher_drawn(idx)
    assert counts.shape == (3, 10) and counts[0].tolist() == [0, 1, 2, 3, 4, 5, 6, 7, 0, 1]
    assert counts[1, 0] == 1  # the next row starts one further on
    logits, loss = model(idx, idx.roll(-1, dims=1))
    assert logits.shape == (3, 10, 1000) and loss.item() > 0


def test_a_drawn_channel_reaches_the_logits_of_later_channels_only():
    """Channel c's value at a step changes channel r's logits at that step for r > c, never
    for r <= c: teacher-forced on the same sequence, every change of the step 0, then channel
    c's alone +3 (both within the joint reach, so the two read differently)."""
    model = joint_model(step_prior=True, momentum_reach=3).eval()
    prompts = torch.randint(300, 700, (2, P, 8), generator=seeded(7))
    still = torch.cat([prompts, prompts[:, -1:]], dim=1)  # the step after the prompt: no change
    for c in (0, 3, 6):
        moved = still.clone()
        moved[:, P, c] += 3
        outputs = [
            sample(
                model, prompts, P + 1, DRAW, cached=False, generator=seeded(),
                return_outputs=True, forced=forced,
            )[1][:, 0]  # (N, 8, V): the step's logits, channel by channel
            for forced in (still, moved)
        ]  # fmt: skip
        differs = (outputs[0] - outputs[1]).abs().amax(dim=(0, 2)) > 1e-4
        assert differs.tolist() == [r > c for r in range(8)], c


@pytest.mark.parametrize("head", ["linear", "mlp3"])
def test_the_cached_joint_draw_is_the_models_forward_channel_by_channel(head):
    model = joint_model(head=head, step_prior=True).double().eval()
    prompts = torch.randint(300, 700, (2, P, 8), generator=seeded(3))
    tokens, logits = sample(
        model, prompts, LENGTH, DRAW, generator=seeded(), return_outputs=True, n_per_prompt=2
    )
    assert logits.std(dim=-1).amin() > 1.0  # peaked: a wrong input would show
    oracle_tokens, oracle_logits = sample(
        model, prompts, LENGTH, DRAW, cached=False, generator=seeded(), return_outputs=True,
        n_per_prompt=2,
    )  # fmt: skip
    assert torch.equal(tokens, oracle_tokens)  # the cache draws what the reference draws
    assert (logits - oracle_logits).abs().amax() <= 1e-10
    for c in range(8):  # channel c read the next step's channels 0..c-1, as forward reads them
        rotated = rotate_channels(tokens, c)
        expected = model(rotated[:, :-1], rotated[:, 1:], drawn=c)[0][:, P - 1 :]
        torch.testing.assert_close(logits[:, :, c], expected, rtol=0, atol=1e-10)


def test_a_zero_joint_table_samples_what_the_plain_twin_samples():
    plain = peaked(ChatEMG(preset("chatemg_tiny", n_layer=1, block_size=LENGTH, step_prior=True)))
    joint = ChatEMG(replace(plain.config, joint_channels=True))
    assert not joint.joint_table.any()  # where training starts
    joint.load_state_dict(plain.state_dict() | {"joint_table": joint.joint_table}, strict=True)
    prompts = torch.randint(0, 1000, (2, P, 8), generator=seeded(5))
    expected = sample(plain, prompts, LENGTH, DRAW, generator=seeded(), n_per_prompt=2)
    for cached in (True, False):
        out = sample(
            joint.eval(), prompts, LENGTH, DRAW, cached=cached, generator=seeded(), n_per_prompt=2
        )
        assert torch.equal(out, expected)


def test_planted_weights_make_each_channel_follow_the_one_drawn_before_it():
    """The mechanism with weights set by hand: a step prior peaked at no change, and a joint
    table that favours the change of the channel drawn just before (position n - 1): channel
    0 draws alone, each later one after it, so the changes of a step correlate; with the table
    zeroed (the plain model) they do not."""
    torch.manual_seed(0)
    config = dict(n_layer=1, block_size=32, step_prior=True, joint_channels=True, joint_reach=6)
    model = ChatEMG(preset("chatemg_tiny", **config))
    V, C, reach = 1000, model.config.n_embd, model.config.joint_reach
    with torch.no_grad():
        model.lm_head.weight.zero_()  # logits from the priors alone
        model.step_logits.copy_(-torch.arange(-(V - 1), V).abs().float() / 2)
        rows = model.joint_table.view(7, 2 * reach + 2, -1)  # (position, change or mark, ...)
        rows[6, : 2 * reach + 1, C:] = 6.0 * torch.eye(2 * reach + 1)  # position 7 = n - 1
    model.eval()
    prompts = torch.full((4, 8, 8), 500)

    def cross_correlation() -> float:
        out = sample(model, prompts, 32, DRAW, generator=seeded(), n_per_prompt=2).numpy()
        return continuation_fidelity(out, out, 8)["cross_corr_changes"]

    assert cross_correlation() > 0.8
    with torch.no_grad():
        model.joint_table.zero_()
    assert abs(cross_correlation()) < 0.1


def trained(joint: bool, chunks: list[np.ndarray], steps: int = 20) -> ChatEMG:
    """A one-layer ChatEMG taught ``steps`` Adam steps of 16 windows (all rotations), its step
    prior started at the chunks' change histogram: seconds, no Lightning."""
    torch.manual_seed(0)
    config = dict(n_layer=1, block_size=LENGTH, step_prior=True, joint_reach=8)
    model = ChatEMG(preset("chatemg_tiny", **config, joint_channels=joint))
    model.start_step_prior(torch.from_numpy(step_change_log_probs(chunks)).float())
    windows = ChunkWindows(chunks, LENGTH + 1, 1, 8, False, whole_step=joint)
    optimiser = torch.optim.Adam(model.parameters(), lr=5e-2)
    gen = seeded(0)
    for _ in range(steps):
        x, y = windows.__getitems__(torch.randint(0, len(windows), (16,), generator=gen).tolist())
        optimiser.zero_grad()
        model(x, y)[1].backward()
        optimiser.step()
    return model.eval()


def test_trained_briefly_on_correlated_changes_the_joint_draw_correlates_them():
    chunks = correlated_chunks(4)
    real = np.stack([c[:LENGTH] for c in correlated_chunks(8, seed=9)])
    prompts = torch.from_numpy(real[:, :P].astype(np.int64))
    found = {}
    for joint in (False, True):
        out = sample(
            trained(joint, chunks), prompts, LENGTH, DRAW, generator=seeded(), n_per_prompt=4
        )
        fidelity = continuation_fidelity(real, out.numpy().reshape(8, 4, LENGTH, 8), P)
        found[joint] = fidelity["cross_corr_changes"]
    assert fidelity["cross_corr_changes_real"] > 0.9
    assert found[True] > 0.4  # 0.75 measured
    assert abs(found[False]) < 0.1  # each channel alone: 0 by construction


def tiny_joint_generator(**train) -> ChatEMGGenerator:
    recipe = dict(
        max_steps=4, batch_size=8, warmup_steps=1, val_every_steps=2, val_batches=2,
        progress_bar=False, lr=3e-3,
    )  # fmt: skip
    model = preset(
        "chatemg_tiny", n_layer=1, block_size=LENGTH, step_prior=True, joint_channels=True
    )
    return ChatEMGGenerator(
        model=model, train=TrainConfig(**recipe | train), completions_per_prompt=2
    )


def test_a_joint_generator_trains_seeded_stores_and_reloads(tmp_path):
    chunks = correlated_chunks(4, length=100)
    store = GeneratorStore(tmp_path)
    first = tiny_joint_generator()
    assert fit_or_load(first, chunks, Intent.OPEN, 0, store) is False  # trained, stored
    assert first.network.joint_table.any()  # the teacher-forced steps reached the table
    again = tiny_joint_generator()
    again.fit(chunks, seed=0)
    for a, b in zip(
        first.network.state_dict().values(), again.network.state_dict().values(), strict=True
    ):
        assert torch.equal(a, b)  # the same seed, the same weights
    windows = np.stack([c[:LENGTH] for c in correlated_chunks(3, seed=4)])
    out = first.complete(windows, P, seed=0)
    np.testing.assert_array_equal(out, first.complete(windows, P, seed=0))
    assert not np.array_equal(out, first.complete(windows, P, seed=1))
    reloaded = tiny_joint_generator()
    assert fit_or_load(reloaded, chunks, Intent.OPEN, 0, store) is True
    np.testing.assert_array_equal(reloaded.complete(windows, P, seed=0), out)
    assert reloaded.nll(windows) == pytest.approx(first.nll(windows))
    # the option is part of the model's key; the plain model keeps the key it always had
    plain = tiny_joint_generator()
    plain.model = replace(plain.model, joint_channels=False)
    assert reuse_key(plain, chunks, Intent.OPEN, 0) != reuse_key(first, chunks, Intent.OPEN, 0)
    assert "joint_channels" not in plain.settings()["model"]
    assert first.settings()["model"]["joint_channels"] is True


def test_the_joint_nll_reads_the_channels_before_each_one():
    """Teacher-forced NLL of a joint model scores channel r given channels 0..r-1 of the same
    step: on correlated changes, below the same network's with the joint table zeroed."""
    chunks = correlated_chunks(4)
    model = trained(True, chunks)
    generator = ChatEMGGenerator(model=model.config)
    generator.network = model
    windows = np.stack([c[:LENGTH] for c in correlated_chunks(4, seed=9)])
    joint = generator.nll(windows)
    with torch.no_grad():
        model.joint_table.zero_()
    assert joint < generator.nll(windows) - 0.1


def test_the_joint_table_keeps_stored_keys_and_decodes_eagerly():
    cpu = instantiate(group_option("generator", "chatemg"))
    table = replace(cpu.model, joint_channels=True)
    assert "joint_channels" not in cpu.settings()["model"]  # stored models keep their keys
    assert cpu.settings()["model"] != ChatEMGGenerator(model=table).settings()["model"]
    with pytest.raises(ValueError, match="joint_channels"):
        ChatEMGGenerator(model=table, compile="inductor")
    assert ChatEMGGenerator(model=table, compile="auto").compile == "auto"  # eager then
    with pytest.raises(ValueError, match="joint_channels"):
        sample(
            joint_model(),
            torch.zeros((1, P, 8), dtype=torch.long),
            LENGTH,
            DRAW,
            compile="onnxruntime",
        )
    with pytest.raises(ValueError, match="joint_channels"):
        variational_preset("chatemg_tiny", joint_channels=True)
    with pytest.raises(ValueError, match="joint_reach"):
        preset("chatemg_tiny", joint_channels=True, joint_reach=0)
