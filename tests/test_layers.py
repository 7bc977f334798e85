"""Layers point one way, and packages are entered by their door: read from the import statements.

The rules, and the drawing of the floors, are docs/architecture.md's; this file holds the
package to them. Every part of ``chatemg`` has a floor; a module imports only parts on floors
below its own, so no import runs back up and parts on one floor know nothing of each other.
The floors are the measured ones: a part sits one floor above the highest part it imports, so
the drawing says how deep each part really reaches. Peers that the floors alone do not keep
apart (generators and classifiers, session and report) are held apart by name
(``STRANGERS``). The readers (``data``) know nothing of the protocol that splits what they
read; the generators know nothing of where trained models are kept (``zoo``), and inside them
each room (scoring, networks, decoding) imports only rooms below its own.

Code outside a package (other packages, ``benchmarks/``) imports its face (``__init__``) or the
submodules that the face names in ``__all__``, and so on through each sub-package's face. Tests
are exempt: a unit test reaches the module it tests, private helpers included.
"""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "src" / "chatemg"
FLOORS = [
    ["errors", "intents", "provenance", "conf", "paper", "stats", "lightning_support"],
    ["config", "recording", "tracking", "verdict", "power"],
    ["mlflow_models", "data", "classifiers", "report"],
    ["protocol"],
    ["generators"],
    ["zoo"],
    ["synthesis"],
    ["session"],
    ["bench", "cli"],
]
#: Parts a floor does not keep apart that must know nothing of each other all the same: peers
#: of the design whose imports happen to put one below the other.
STRANGERS = [("generators", "classifiers"), ("session", "report")]
FLOOR = {part: level for level, parts in enumerate(FLOORS) for part in parts}


def imports(path: Path, top_level_only: bool = False) -> set[str]:
    """The modules ``path`` imports (``from chatemg.x import y`` -> ``chatemg.x``,
    ``from chatemg import x`` -> ``chatemg.x``)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    nodes = tree.body if top_level_only else ast.walk(tree)
    found = set()
    for node in nodes:
        if isinstance(node, ast.ImportFrom) and node.module == "chatemg":  # from chatemg import x
            found.update(f"chatemg.{alias.name}" for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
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


#: The package's own face, ``chatemg/__init__.py``: part of no floor, so it imports no part.
FACE = PACKAGE / "__init__.py"


def test_the_packages_face_imports_no_part():
    assert not [m for m in imports(FACE) if m.split(".")[0] == "chatemg"]


@pytest.mark.parametrize(
    "path", [p for p in sources() if p != FACE], ids=lambda p: str(p.relative_to(PACKAGE))
)
def test_a_module_imports_only_floors_below_its_own(path):
    me = part_of(path)
    for module in imports(path):
        parts = module.split(".")
        if parts[0] != "chatemg" or len(parts) < 2 or parts[1] == me:
            continue
        assert FLOOR[parts[1]] < FLOOR[me], f"{path.relative_to(PACKAGE)} imports {module}"


def _parts_imported(part: str) -> set[str]:
    """The other parts of ``chatemg`` that ``part``'s modules import."""
    found = set()
    for path in sources():
        if part_of(path) == part:
            found |= {m.split(".")[1] for m in imports(path) if m.startswith("chatemg.")}
    return found - {part}


def test_every_part_sits_on_its_measured_floor():
    """docs/architecture.md draws the floors the imports measure: a part one floor above the
    highest part it imports (a leaf on the first), so the page never claims a depth the code
    does not have. A new import that lifts a part: move it up in FLOORS and on the page."""
    for part in FLOOR:
        measured = 1 + max((FLOOR[p] for p in _parts_imported(part)), default=-1)
        assert FLOOR[part] == measured, (
            f"{part} sits on floor {FLOOR[part] + 1}, measured {measured + 1}"
        )


@pytest.mark.parametrize("pair", STRANGERS, ids="-".join)
def test_strangers_know_nothing_of_each_other(pair):
    """The rule above, said for pairs the floors alone do not keep apart."""
    one, other = pair
    assert other not in _parts_imported(one) and one not in _parts_imported(other)


def test_the_data_layer_does_not_import_the_protocol():
    """The rule above, said for the case it once missed (``data -> protocol``)."""
    for path in (PACKAGE / "data").rglob("*.py"):
        assert not [m for m in imports(path) if m.startswith("chatemg.protocol")], path


def doors(package: str) -> set[str]:
    """The names a package's face lists in ``__all__`` (``package``: ``zoo`` or, for a
    sub-package, ``generators/scoring``)."""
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
    """Through every door on the way: ``chatemg.generators.scoring.scores`` needs ``scoring``
    in the generators' face and ``scores`` in the scoring face."""
    here = path.relative_to(PACKAGE).parts[:-1] if path.is_relative_to(PACKAGE) else ()
    for module in imports(path):
        parts = module.split(".")
        if parts[0] != "chatemg":
            continue
        for depth in range(1, len(parts) - 1):
            package = parts[1 : depth + 1]
            if tuple(package) == tuple(here[:depth]) or not (PACKAGE.joinpath(*package)).is_dir():
                continue  # inside that package, or a module rather than a package
            assert parts[depth + 1] in doors("/".join(package)), (
                f"{path.relative_to(ROOT)} imports {module}: not in"
                f" chatemg.{'.'.join(package)}.__all__"
            )


#: The rooms of ``generators/`` (docs/architecture.md, rule 3), lowest first; its top-level
#: modules (the generators themselves) stand above them all. A room's face (``__init__``) is
#: in its room, the generators' face at the top level.
GENERATOR_ROOMS = ["scoring", "networks", "decoding"]


def room_of(path: Path) -> int:
    """A ``generators/`` module's room floor (the top level above every room)."""
    part = path.relative_to(PACKAGE / "generators").parts
    return GENERATOR_ROOMS.index(part[0]) if len(part) > 1 else len(GENERATOR_ROOMS)


@pytest.mark.parametrize(
    "path",
    sorted((PACKAGE / "generators").rglob("*.py")),
    ids=lambda p: str(p.relative_to(PACKAGE)),
)
def test_the_generators_rooms_import_only_rooms_below_their_own(path):
    me = room_of(path)
    for module in imports(path):
        parts = module.split(".")
        if parts[:2] != ["chatemg", "generators"] or len(parts) < 3:
            continue
        if parts[2] in GENERATOR_ROOMS:
            other = GENERATOR_ROOMS.index(parts[2])
            assert other <= me, f"{path.relative_to(PACKAGE)} imports {module}"
        else:  # a top-level module: only the top level imports those
            assert me == len(GENERATOR_ROOMS), f"{path.relative_to(PACKAGE)} imports {module}"


def test_generators_has_its_rooms():
    rooms = {p.name for p in (PACKAGE / "generators").iterdir() if (p / "__init__.py").is_file()}
    assert rooms == set(GENERATOR_ROOMS)


def test_the_cell_and_the_methods_know_nothing_of_each_other():
    """They share ``bench/spec.py``; a method returns what it computed and the cell merges it."""
    cell, methods = PACKAGE / "bench" / "cell.py", PACKAGE / "bench" / "methods.py"
    assert "chatemg.bench.methods" not in imports(cell)
    assert "chatemg.bench.cell" not in imports(methods)
    spec = imports(PACKAGE / "bench" / "spec.py")
    assert not [m for m in spec if m.startswith("chatemg.bench")]  # a leaf of bench


def test_the_architecture_page_names_every_part():
    page = (ROOT / "docs" / "architecture.md").read_text(encoding="utf-8")
    assert {part for part in FLOOR if part not in page} == set()
    assert {room for room in GENERATOR_ROOMS if room not in page} == set()


def test_the_multirun_callback_imports_the_report_stack_only_when_it_writes_one():
    top = imports(PACKAGE / "bench" / "callbacks.py", top_level_only=True)
    assert not [m for m in top if m.startswith("chatemg.report")]
    assert "chatemg.report.build" in imports(PACKAGE / "bench" / "callbacks.py")
