"""What the repository itself must keep true: committed reports stay lean and portable.

A report is regenerated with every sweep and git keeps every version, so a folder under
reports/ holds only report.md, appendix.md, report.json, tables and summary PNGs (HTML and
per-run panels live in MLflow), and names no machine path that nobody else can open. A report
in the findings-first form (its report.json has a ``summary``) opens with its findings: a
reader finds the verdicts in the first screen of a file small enough to read.
"""

import json
import re
from pathlib import Path

import pytest

REPORTS = Path(__file__).resolve().parents[1] / "reports"
MAX_FOLDER_BYTES = 2 * 1024 * 1024
ALLOWED = re.compile(
    r"^(report\.md|appendix\.md|report\.json|tables/[^/]+\.tex|figures/[^/]+\.png)$"
)
FIRST_SCREEN = 40  # lines
MAX_REPORT_MD_BYTES = 40_000
MAX_LINE = 400
VERDICTS = {"helps", "hurts", "equivalent", "inconclusive", "not testable"}
ABSOLUTE_PATH = re.compile(r'(sqlite:////|file:///|[ "(=]/[A-Za-z0-9_.-]+/[A-Za-z0-9_.-]+/)')
FOLDERS = sorted(p for p in REPORTS.iterdir() if p.is_dir()) if REPORTS.is_dir() else []


def _numbers(folder: Path) -> dict:
    path = folder / "report.json"
    return json.loads(path.read_text(encoding="utf-8")) if path.is_file() else {}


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


FINDINGS_FIRST = [f for f in FOLDERS if "summary" in _numbers(f)] if FOLDERS else []


@pytest.mark.parametrize("folder", FINDINGS_FIRST, ids=lambda p: p.name)
def test_a_findings_first_report_opens_with_its_verdicts(folder):
    markdown = (folder / "report.md").read_text(encoding="utf-8")
    lines = markdown.splitlines()
    first = "\n".join(lines[:FIRST_SCREEN])
    assert "## Findings" in first and "](figures/" in first
    assert re.search(r"^\|.*\bverdict\b.*\|$", first, re.IGNORECASE | re.MULTILINE), "no verdicts"
    assert len(markdown.encode()) < MAX_REPORT_MD_BYTES
    assert max(len(line) for line in lines) <= MAX_LINE
    summary = _numbers(folder)["summary"]
    assert summary and {e["verdict"] for e in summary} <= VERDICTS
    for entry in summary:
        assert {"verdict", "estimate", "ci_low", "ci_high", "margin"} <= set(entry)
        assert entry["verdict"] in first


def test_the_path_check_catches_what_it_must():
    assert ABSOLUTE_PATH.search("tracking URI : sqlite:////work/runs/public/mlflow.db")
    assert ABSOLUTE_PATH.search('"root": "/home/me/data"')
    assert not ABSOLUTE_PATH.search("tracking URI : sqlite:///runs/public/mlflow.db")
    assert ALLOWED.match("figures/accuracy.png") and not ALLOWED.match("figures/runs/a/tsne.png")
    assert not ALLOWED.match("report.html")
