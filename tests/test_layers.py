"""Layers point one way, and packages are entered by their door: read from the import statements.

Every part of ``chatemg`` has a floor; a module imports only parts on floors below its own, so
no import runs back up and parts on one floor (generators and classifiers, session and report)
know nothing of each other. The readers (``data``) know nothing of the protocol that splits
what they read; the generators know nothing of where trained models are kept (``zoo``).

Code outside a package (other packages, ``benchmarks/``) imports its face (``__init__``) or the
submodules that the face names in ``__all__``. Tests are exempt: a unit test reaches the module
it tests, private helpers included.
"""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "src" / "chatemg"
FLOORS = [
    ["errors", "intents", "provenance", "conf"],
    ["config"],
    ["recording", "tracking", "lightning_support", "stats"],
    ["mlflow_models", "data", "verdict"],
    ["protocol"],
    ["generators", "classifiers"],
    ["zoo"],
    ["synthesis"],
    ["session", "report"],
    ["bench"],
    ["cli"],
]
FLOOR = {part: level for level, parts in enumerate(FLOORS) for part in parts}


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


def part_of(path: Path) -> str:
    return path.relative_to(PACKAGE).parts[0].removesuffix(".py")


def sources() -> list[Path]:
    return sorted(PACKAGE.rglob("*.py"))


def test_every_part_has_a_floor():
    assert {part_of(p) for p in sources()} - {"__init__"} == set(FLOOR)


@pytest.mark.parametrize("path", sources(), ids=lambda p: str(p.relative_to(PACKAGE)))
def test_a_module_imports_only_floors_below_its_own(path):
    me = part_of(path)
    if me == "__init__":
        return
    for module in imports(path):
        parts = module.split(".")
        if parts[0] != "chatemg" or len(parts) < 2 or parts[1] == me:
            continue
        assert FLOOR[parts[1]] < FLOOR[me], f"{path.relative_to(PACKAGE)} imports {module}"


def test_the_data_layer_does_not_import_the_protocol():
    """The rule above, said for the case it once missed (``data -> protocol``)."""
    for path in (PACKAGE / "data").rglob("*.py"):
        assert not [m for m in imports(path) if m.startswith("chatemg.protocol")], path


def doors(package: str) -> set[str]:
    """The names a package's face lists in ``__all__``."""
    tree = ast.parse((PACKAGE / package / "__init__.py").read_text(encoding="utf-8"))
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(
            isinstance(t, ast.Name) and t.id == "__all__" for t in node.targets
        ):
            return set(ast.literal_eval(node.value))
    return set()


OUTSIDE = sources() + sorted((ROOT / "benchmarks").glob("*.py"))


@pytest.mark.parametrize("path", OUTSIDE, ids=lambda p: str(p.relative_to(ROOT)))
def test_code_outside_a_package_enters_by_its_door(path):
    inside = part_of(path) if path.is_relative_to(PACKAGE) else None
    for module in imports(path):
        parts = module.split(".")
        if parts[0] != "chatemg" or len(parts) < 3 or parts[1] == inside:
            continue
        assert parts[2] in doors(parts[1]), (
            f"{path.relative_to(ROOT)} imports {module}: not in chatemg.{parts[1]}.__all__"
        )


def test_the_multirun_callback_imports_the_report_stack_only_when_it_writes_one():
    top = imports(PACKAGE / "bench" / "callbacks.py", top_level_only=True)
    assert not [m for m in top if m.startswith("chatemg.report")]
    assert "chatemg.report.build" in imports(PACKAGE / "bench" / "callbacks.py")
