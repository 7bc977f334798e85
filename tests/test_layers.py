"""Layers point one way: what a package may import, read from the source's import statements.

The base (``stats``, ``tracking``, ``mlflow_models``, ``synthesis``, ``config``, data, protocol,
generators, classifiers) knows nothing of the benchmark app, the reports or the commands;
reports and the one-session protocol stand on the base, not on the benchmark's internals; and
the multirun callback, loaded by every job, imports the report stack only when it writes one.
"""

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "src" / "chatemg"
BASE = ["stats.py", "tracking.py", "synthesis.py", "config.py", "data", "protocol"]
BASE += ["generators", "classifiers", "recording.py", "intents.py", "errors.py", "mlflow_models.py"]
UPPER = ("chatemg.bench", "chatemg.report", "chatemg.session", "chatemg.cli")
RULES = [(part, UPPER) for part in BASE]
RULES += [("report", ("chatemg.bench", "chatemg.session", "chatemg.cli"))]
RULES += [("session", ("chatemg.bench", "chatemg.report", "chatemg.cli"))]


def imports(path: Path, top_level_only: bool = False) -> set[str]:
    """The modules ``path`` imports (``from chatemg.x import y`` -> ``chatemg.x``)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    nodes = tree.body if top_level_only else ast.walk(tree)
    found = set()
    for node in nodes:
        if isinstance(node, ast.ImportFrom) and node.module:
            found.add(node.module)
        elif isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
    return found


def files(part: str) -> list[Path]:
    target = PACKAGE / part
    return sorted(target.rglob("*.py")) if target.is_dir() else [target]


@pytest.mark.parametrize(("part", "forbidden"), RULES, ids=[part for part, _ in RULES])
def test_a_layer_imports_nothing_above_it(part, forbidden):
    for path in files(part):
        above = sorted(m for m in imports(path) if m.startswith(forbidden))
        assert not above, f"{path.relative_to(PACKAGE)} imports {above}"


def test_the_multirun_callback_imports_the_report_stack_only_when_it_writes_one():
    top = imports(PACKAGE / "bench" / "callbacks.py", top_level_only=True)
    assert not [m for m in top if m.startswith("chatemg.report")]
    assert "chatemg.report.build" in imports(PACKAGE / "bench" / "callbacks.py")
