"""The paper's protocol is written once, in ``chatemg.paper``, and the configs agree with it
(issue 52 item 3)."""

import ast
import re
from pathlib import Path

import pytest
import yaml

from chatemg import paper
from chatemg.bench.spec import CellSpec
from chatemg.session.adapt import AdaptSettings

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "src" / "chatemg"
CONF = PACKAGE / "conf"

#: The protocol's lengths, which no module but ``chatemg/paper.py`` writes as a number.
LENGTHS = {paper.WINDOW_LENGTH: "WINDOW_LENGTH", paper.PROMPT_LENGTH: "PROMPT_LENGTH"}
#: Literals equal to one of them that are not the protocol: (module, the line's text) -> why.
NOT_THE_PROTOCOL = {
    ("generators/networks/model.py", "n_embd=256"): "the paper network's width, not a length",
    ("report/plots.py", "quantize(256,"): "a PNG palette's colours",
}


def _conf(name: str) -> dict:
    return yaml.safe_load((CONF / name).read_text(encoding="utf-8"))


def test_bench_yaml_holds_the_papers_protocol():
    bench = _conf("bench.yaml")
    assert bench["window"]["length"] == paper.WINDOW_LENGTH
    assert bench["window"]["stride"] == paper.WINDOW_STRIDE
    assert bench["prompt_length"] == paper.PROMPT_LENGTH
    assert bench["n_synthetic"] == paper.N_SYNTHETIC


def test_the_paper_experiment_and_the_sessions_unmeasured_count_are_the_papers():
    assert _conf("experiment/paper.yaml")["n_synthetic"] == paper.N_SYNTHETIC
    assert _conf("session_windows.yaml")["unmeasured"] == paper.N_SYNTHETIC


def test_a_generators_fallback_context_is_the_papers_window():
    """``block_size: ${oc.select:window.length,256}``: the context of a generator composed
    outside the bench."""
    fallbacks = {
        path.name: int(found)
        for path in (CONF / "generator").glob("*.yaml")
        for found in re.findall(r"oc\.select:window\.length,(\d+)", path.read_text("utf-8"))
    }
    assert fallbacks, "no generator config reads window.length"
    assert set(fallbacks.values()) == {paper.WINDOW_LENGTH}, fallbacks


def test_the_defaults_are_the_papers():
    spec = CellSpec(method=object)  # type: ignore[arg-type]  (a method is not run here)
    settings = AdaptSettings("lda")
    for window, prompt, n in [
        (spec.window, spec.prompt_length, spec.n_synthetic),
        (settings.window, settings.prompt_length, settings.n_synthetic),
    ]:
        assert (window.length, window.stride) == (paper.WINDOW_LENGTH, paper.WINDOW_STRIDE)
        assert (prompt, n) == (paper.PROMPT_LENGTH, paper.N_SYNTHETIC)


def _literals(path: Path) -> list[tuple[int, int]]:
    """(line, value) of every integer literal in ``path`` equal to a protocol length."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    return [
        (node.lineno, node.value)
        for node in ast.walk(tree)
        if isinstance(node, ast.Constant) and type(node.value) is int and node.value in LENGTHS
    ]


@pytest.mark.parametrize(
    "path",
    [p for p in sorted(PACKAGE.rglob("*.py")) if p.name != "paper.py" or p.parent != PACKAGE],
    ids=lambda p: str(p.relative_to(PACKAGE)),
)
def test_the_prompt_length_and_window_are_written_once(path):
    """A 150 or 256 in code (not in prose) outside ``chatemg/paper.py`` is a second copy of
    the protocol: import ``chatemg.paper`` instead."""
    module = str(path.relative_to(PACKAGE))
    lines = path.read_text(encoding="utf-8").splitlines()
    for line, value in _literals(path):
        excused = [k for k in NOT_THE_PROTOCOL if k[0] == module and k[1] in lines[line - 1]]
        assert excused, (
            f"{module}:{line} writes {value}: use chatemg.paper.{LENGTHS[value]}"
            " (or, if it is no protocol length, say why in NOT_THE_PROTOCOL)"
        )


def test_every_excuse_still_names_a_literal():
    for module, text in NOT_THE_PROTOCOL:
        source = (PACKAGE / module).read_text(encoding="utf-8")
        assert text in source, f"{module} no longer holds {text!r}: drop its excuse"
