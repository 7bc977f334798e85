"""What the repository itself must keep true: committed reports stay lean and portable.

A report is regenerated with every sweep and git keeps every version, so a folder under
reports/ holds only report.md, report.json, tables and summary PNGs (HTML and per-run panels
live in MLflow), and names no machine path that nobody else can open.
"""

import re
from pathlib import Path

import pytest

REPORTS = Path(__file__).resolve().parents[1] / "reports"
MAX_FOLDER_BYTES = 2 * 1024 * 1024
ALLOWED = re.compile(r"^(report\.md|report\.json|tables/[^/]+\.tex|figures/[^/]+\.png)$")
ABSOLUTE_PATH = re.compile(r'(sqlite:////|file:///|[ "(=]/[A-Za-z0-9_.-]+/[A-Za-z0-9_.-]+/)')
FOLDERS = sorted(p for p in REPORTS.iterdir() if p.is_dir()) if REPORTS.is_dir() else []


@pytest.mark.parametrize("folder", FOLDERS, ids=lambda p: p.name)
def test_a_committed_report_is_lean_and_portable(folder):
    files = [p for p in folder.rglob("*") if p.is_file()]
    assert sum(p.stat().st_size for p in files) < MAX_FOLDER_BYTES
    stray = [
        str(p.relative_to(folder)) for p in files if not ALLOWED.match(str(p.relative_to(folder)))
    ]
    assert not stray, f"not for git (build them with --html / --run-figures): {stray}"
    for path in files:
        if path.suffix in (".md", ".json", ".tex"):
            found = ABSOLUTE_PATH.search(path.read_text(encoding="utf-8"))
            assert found is None, f"{path.name} names a machine path: {found.group(0)!r}"


def test_the_path_check_catches_what_it_must():
    assert ABSOLUTE_PATH.search("tracking URI : sqlite:////work/runs/public/mlflow.db")
    assert ABSOLUTE_PATH.search('"root": "/home/me/data"')
    assert not ABSOLUTE_PATH.search("tracking URI : sqlite:///runs/public/mlflow.db")
    assert ALLOWED.match("figures/accuracy.png") and not ALLOWED.match("figures/runs/a/tsne.png")
    assert not ALLOWED.match("report.html")
