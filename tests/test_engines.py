"""The engines of the static step: the modes of ``generator.compile`` and their one table, and
the optional engines (OpenVINO, ONNX Runtime) on the oracle's logits to 1e-4 on the very same
sequences, skipped where not installed."""

import ast
import re
from pathlib import Path
from typing import get_args

import pytest
import torch

from chatemg.cli import adapt
from chatemg.errors import ChatEMGError
from chatemg.generators import ChatEMG, ChatEMGGenerator, Persistence, sample
from chatemg.generators.decoding import engines, onnx_engine
from chatemg.generators.decoding.sampling import CategoricalDraw
from chatemg.generators.variational import VariationalGenerator
from chatemg.intents import Intent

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


def test_compile_names_an_engine_off_or_auto():
    cpu = torch.device("cpu")
    for name, engine in engines.ENGINES.items():  # named: that engine, however small the call
        assert engines.step_engine(name, 1, cpu) is engine
    assert engines.step_engine("off", 10**9, cpu) is None
    assert engines.step_engine(False, 10**9, cpu) is None  # YAML's unquoted off
    assert engines.step_engine("auto", engines.AUTO_MIN_STEPS - 1, cpu) is None
    assert engines.ENGINES[engines.AUTO_ENGINE].installed()
    assert set(get_args(engines.CompileMode)) == set(engines.COMPILE_MODES)  # the type, too
    cpu_only = [name for name, engine in engines.ENGINES.items() if engine.cpu_only]
    for name in cpu_only:
        with pytest.raises(ValueError, match="on CPU only"):
            engines.step_engine(name, 1, torch.device("cuda"))


@pytest.mark.parametrize("mode", ["on", True, "sometimes"], ids=["on", "yaml-on", "unknown"])
def test_a_mode_that_names_nothing_is_refused_in_one_line(mode):
    """``on``, inductor's old alias, is gone; a config that gives it (or YAML's unquoted on, a
    boolean) is refused when its generator is made, before any training."""
    modes = re.escape(", ".join(engines.COMPILE_MODES))
    with pytest.raises(ValueError, match=f"is not a mode; give one of {modes}$") as refused:
        engines.compile_mode(mode)
    assert "\n" not in str(refused.value)
    for make in (ChatEMGGenerator, VariationalGenerator):
        with pytest.raises(ValueError, match="is not a mode"):
            make(compile=mode)
    assert ChatEMGGenerator(compile=False).compile == "off"


def test_no_module_but_engines_names_an_engine():
    """The engine list stands in one place: no other module of the package holds an engine's
    name as a string (a second list, a branch on the name, a backend named beside the table).
    The grep reads string constants, so a docstring that mentions an engine is no hit."""
    package = Path(engines.__file__).parents[2]
    hits = []
    for path in sorted(package.rglob("*.py")):
        if path == Path(engines.__file__):
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Constant) and node.value in engines.ENGINES:
                hits.append(f"{path.relative_to(package)}:{node.lineno} {node.value!r}")
    assert hits == []


def test_chatemg_adapt_offers_the_modes_and_sets_one_on_every_generator_that_decodes(
    monkeypatch, tmp_path, capsys
):
    """Its --compile choices are the table's; the variational generator takes the mode as
    ChatEMG's does (a generator that does not decode has no mode). The command stops right
    after, where it would read the window lengths."""
    (choice,) = [a for a in adapt.parser()._actions if "--compile" in a.option_strings]
    assert tuple(choice.choices) == engines.COMPILE_MODES
    generators = {Intent.RELAX: ChatEMGGenerator(), Intent.OPEN: VariationalGenerator()}
    generators[Intent.CLOSE] = Persistence()
    monkeypatch.setattr(adapt, "check_reachable", lambda uri: None)
    monkeypatch.setattr(adapt, "_generators", lambda args: (generators, {}, []))

    def stop(*args: object) -> None:
        raise ChatEMGError("stopped after the modes were set")

    monkeypatch.setattr(adapt, "window_lengths", stop)
    argv = ["rec.csv", "--generator-keys", "relax=a,open=b,close=c", "--out", str(tmp_path)]
    assert adapt.main([*argv, "--compile", "onnxruntime"]) == 2
    assert "stopped after" in capsys.readouterr().err
    assert generators[Intent.RELAX].compile == generators[Intent.OPEN].compile == "onnxruntime"
    with pytest.raises(SystemExit):
        adapt.main([*argv, "--compile", "on"])
    assert "invalid choice: 'on'" in capsys.readouterr().err
