"""Small modules with one job: no module of the package over 500 lines, and the report's
assembler under 400, since it only puts the sections the report's rooms build in order. A
module past its limit is split by what its parts do, not trimmed to fit."""

from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "src" / "chatemg"
MAX_LINES = 500
ASSEMBLER = PACKAGE / "report" / "build.py"
MAX_ASSEMBLER_LINES = 399  # under 400
MODULES = sorted(PACKAGE.rglob("*.py"))


def _lines(path: Path) -> int:
    return len(path.read_text(encoding="utf-8").splitlines())


@pytest.mark.parametrize("module", MODULES, ids=lambda p: str(p.relative_to(PACKAGE)))
def test_no_module_is_over_its_limit(module):
    limit = MAX_ASSEMBLER_LINES if module == ASSEMBLER else MAX_LINES
    assert _lines(module) <= limit, (
        f"{module.relative_to(PACKAGE)}: {_lines(module)} lines, over {limit}: split it"
    )


def test_the_package_is_found():
    assert ASSEMBLER in MODULES and len(MODULES) > 50
