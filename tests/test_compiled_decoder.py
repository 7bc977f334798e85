"""The static-shape decoding step: equal to the growing cache, compiled once per chunk shape
to the same tokens as the eager step, and never touching the compiler with compile off."""

import json
import subprocess
import sys
import textwrap

import pytest
import torch

from chatemg.generators import ChatEMG, preset, sample
from chatemg.generators.decoding import engines, static_decoder
from chatemg.generators.decoding.decoder import RotationDecoder
from chatemg.generators.decoding.sampling import CategoricalDraw

from builders import peaked, tiny_peaked

P, LENGTH = 6, 20


@pytest.mark.parametrize("block", [4, 32])
def test_the_masked_static_cache_equals_the_growing_cache(block, monkeypatch):
    """Step by step on the same teacher-forced tokens, no compiler: every step's outputs and,
    at the end, every key and value both caches hold (float64, so only rounding differs),
    whether the step attends to blocks of 4 positions or to all 13 at once."""
    monkeypatch.setattr(static_decoder, "CAPACITY_BLOCK", block)
    model = peaked(ChatEMG(preset("chatemg_tiny", head="mlp3", step_prior=True))).double()
    gen = torch.Generator().manual_seed(1)
    p, m, n = 2, 3, 8
    tokens = torch.randint(0, 1000, (p, m, LENGTH, n), generator=gen)
    tokens[:, 1:, :P] = tokens[:, :1, :P]  # completions of one prompt share it
    decoder = RotationDecoder(model)
    prefix = decoder.new_prefix(p, P)
    decoder.prefill(tokens[:, 0, :P], prefix)
    growing = decoder.new_suffix(p, m, LENGTH - 1 - P)
    static = static_decoder.new_static_suffix(decoder, p, m, LENGTH - 1 - P)
    for t in range(P, LENGTH - 1):
        current, previous = tokens[:, :, t].contiguous(), tokens[:, :, t - 1].contiguous()
        expected = decoder.step(current, previous, t, prefix, growing)
        window = static_decoder.suffix_window(static, t - P)
        got = static_decoder.static_step(
            decoder, current, previous, torch.tensor(t), prefix, window
        )
        torch.testing.assert_close(got, expected, rtol=0, atol=1e-10)
    torch.testing.assert_close(static, growing, rtol=0, atol=1e-12)  # all positions written
    assert expected.std() > 0.1


@pytest.mark.slow  # inductor compiles for real (~11 s); the static step's equality stays above
def test_compiled_and_eager_steps_draw_the_same_tokens_and_compile_once(request, monkeypatch):
    """One compile per block for the whole call (every step index of a block shares its graph:
    13 new positions in blocks of 8, 2 graphs) and none for another model of the same config;
    the tokens of one seed are the eager step's. Logits agree to
    1e-4, not bit for bit: inductor fuses the norms, activations and softmax into loops that
    round in another order (measured ~5e-6 on these weights)."""
    import torch._dynamo.config
    from torch._dynamo.utils import counters

    limit = torch._dynamo.config.recompile_limit
    cache = request.config.cache.mkdir("inductor")  # warm from the second run on
    monkeypatch.setenv("TORCHINDUCTOR_CACHE_DIR", str(cache))
    monkeypatch.setattr(static_decoder, "CAPACITY_BLOCK", 8)
    prompts = torch.randint(0, 1000, (2, P, 8), generator=torch.Generator().manual_seed(7))
    draw = CategoricalDraw()

    def run(model: ChatEMG, compile: str) -> tuple[torch.Tensor, torch.Tensor]:
        return sample(
            model, prompts, LENGTH, draw, generator=torch.Generator().manual_seed(3),
            n_per_prompt=3, return_outputs=True, compile=compile,
        )  # fmt: skip

    model = tiny_peaked()
    graphs = counters["stats"]["unique_graphs"]
    compiled, compiled_logits = run(model, "inductor")
    assert counters["stats"]["unique_graphs"] == graphs + 2
    eager, eager_logits = run(model, "off")
    assert torch.equal(compiled, eager)
    torch.testing.assert_close(compiled_logits, eager_logits, rtol=0, atol=1e-4)
    assert eager_logits.std(dim=-1).amin() > 1.0  # peaked: a wrong step would show

    again = ChatEMG(model.config)  # the same config, other weights: no second compile
    assert torch.equal(run(peaked(again, seed=5), "inductor")[0], run(again, "off")[0])
    assert counters["stats"]["unique_graphs"] == graphs + 2
    assert torch._dynamo.config.recompile_limit == limit  # raised for the step's calls only


PROBE = textwrap.dedent(
    """
    import json, sys
    import torch
    from chatemg.generators import ChatEMG, preset, sample
    from chatemg.generators.decoding import engines
    from chatemg.generators.decoding.sampling import CategoricalDraw

    calls = []

    def tripwire(*args, **kwargs):
        calls.append(args)
        raise RuntimeError("torch.compile called")

    torch.compile = tripwire
    engines.AUTO_MIN_STEPS = 1  # so that auto would compile these calls
    model = ChatEMG(preset("chatemg_tiny", n_layer=1, block_size=24))
    prompts = torch.randint(0, 1000, (2, 6, 8))
    seen = {}
    for mode in ("off", "auto"):
        before = set(sys.modules)
        try:
            sample(model, prompts, 20, CategoricalDraw(), n_per_prompt=3, compile=mode)
        except RuntimeError:
            assert calls
        new = set(sys.modules) - before
        compiler = ("torch._inductor", "torch._dynamo", "torch.compiler")
        compiler += ("openvino", "onnx", "torch.onnx")  # onnx: onnxruntime, onnxscript too
        new = sorted(m for m in new if m.startswith(compiler))
        seen[mode] = {"called": bool(calls), "new": new}
    print(json.dumps(seen))
    """
)


def test_compile_off_never_imports_or_calls_the_compiler():
    """Off: no call of ``torch.compile`` and no compiler module imported while sampling (the
    ones lightning imports with the package are there before), nor an engine's (OpenVINO,
    ONNX Runtime and their exporters' packages), in a fresh process with
    ``torch.compile`` replaced by a tripwire. The same probe trips with ``auto`` on a call
    large enough, so it can fail."""
    done = subprocess.run(
        [sys.executable, "-c", PROBE], capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0, done.stderr
    seen = json.loads(done.stdout.strip().splitlines()[-1])
    assert seen["off"] == {"called": False, "new": []}
    assert seen["auto"]["called"]


def test_the_compile_cache_lives_under_the_users_cache_directory(monkeypatch, tmp_path):
    monkeypatch.setenv("CHATEMG_CACHE", str(tmp_path / "c"))
    assert engines.compile_cache_dir() == tmp_path / "c" / "inductor"
    monkeypatch.delenv("CHATEMG_CACHE")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "x"))
    assert engines.compile_cache_dir() == tmp_path / "x" / "chatemg" / "inductor"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "h"))
    assert engines.compile_cache_dir() == tmp_path / "h" / ".cache" / "chatemg" / "inductor"
