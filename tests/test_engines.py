"""The static step on the optional engines (OpenVINO, ONNX Runtime): the oracle's logits to
1e-4 on the very same sequences, picked by ``generator.compile``, skipped where not installed."""

import pytest
import torch

from chatemg.generators import ChatEMG, sample
from chatemg.generators.decoding import onnx_engine, static_decoder
from chatemg.generators.decoding.sampling import CategoricalDraw

from builders import peaked, tiny_peaked

P, LENGTH = 6, 20
ENGINE_PACKAGES = {"openvino": ("openvino",), "onnxruntime": ("onnxruntime", "onnxscript")}


def needs(engine: str) -> None:
    """Skip the test, saying which package is missing, unless ``engine``'s are installed."""
    for package in ENGINE_PACKAGES[engine]:
        pytest.importorskip(package, reason=f"{engine} needs {package} (an optional extra)")


PROMPTS = torch.randint(0, 1000, (2, P, 8), generator=torch.Generator().manual_seed(7))


def cached(model: ChatEMG, compile: str) -> tuple[torch.Tensor, torch.Tensor]:
    return sample(
        model, PROMPTS, LENGTH, CategoricalDraw(), generator=torch.Generator().manual_seed(3),
        n_per_prompt=3, return_outputs=True, compile=compile,
    )  # fmt: skip


def oracle(model: ChatEMG, forced: torch.Tensor) -> torch.Tensor:
    """The reference algorithm's logits, teacher-forced on ``forced``: the same sequences."""
    return sample(
        model, PROMPTS, LENGTH, CategoricalDraw(), cached=False,
        generator=torch.Generator().manual_seed(3), n_per_prompt=3, return_outputs=True,
        forced=forced,
    )[1]  # fmt: skip


def assert_oracles(model: ChatEMG, engine: str) -> None:
    """The engine's logits within 1e-4 of the oracle on the engine's own samples, and the eager
    step's tokens (peaked logits: a wrong step would show, a near-tie draw is rare)."""
    tokens, logits = cached(model, engine)
    torch.testing.assert_close(logits, oracle(model, tokens), rtol=0, atol=1e-4)
    assert torch.equal(tokens, cached(model, "off")[0])
    assert logits.std(dim=-1).amin() > 1.0


# the engines' own tests run with the slow suite (CI runs it): an export or a conversion is
# seconds (ONNX Runtime's two ~8 s), and no default path decodes on an engine
@pytest.mark.slow
def test_openvinos_logits_are_the_oracles():
    needs("openvino")
    assert_oracles(tiny_peaked(), "openvino")


@pytest.mark.slow
def test_onnx_runtimes_logits_are_the_oracles_and_follow_the_weights(monkeypatch):
    """The oracle's logits; one export serves later calls on the same weights; a weight written
    in place (training, a reloaded state) gets a new export, not the old weights' outputs."""
    needs("onnxruntime")
    exports = []
    session = onnx_engine._session
    monkeypatch.setattr(onnx_engine, "_session", lambda *a: exports.append(1) or session(*a))
    model = tiny_peaked()
    assert_oracles(model, "onnxruntime")
    assert_oracles(model, "onnxruntime")
    assert len(exports) == 1
    peaked(model, seed=5)  # the same modules, their weights overwritten
    assert_oracles(model, "onnxruntime")
    assert len(exports) == 2


def test_compile_names_an_engine_and_on_is_inductor():
    cpu = torch.device("cpu")
    for engine in static_decoder.ENGINES:  # named: that engine, however small the call
        assert static_decoder.step_engine(engine, 1, cpu) == engine
    assert static_decoder.step_engine("on", 1, cpu) == "inductor"
    assert static_decoder.step_engine(True, 1, cpu) == "inductor"
    assert static_decoder.step_engine("off", 10**9, cpu) is None
    assert static_decoder.engine_installed("inductor")
