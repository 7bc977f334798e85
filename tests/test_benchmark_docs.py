"""Benchmarks anyone can rerun: every table in benchmarks/*.md says where its numbers came from,
its commands are whole, and every script prints the machine it ran on.

A table's numbers are what a named command printed at a named commit, on a date, on a machine:
the paragraph right above each table starts with ``Source:`` and names all four (a command in
backticks or in the code block above it). A command in a code block or a ``Source:`` line holds
no placeholder (``<store>``, ``[--flag]``) for a reader to guess.
"""

import re
from pathlib import Path

import pytest

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"
PAGES = sorted(BENCHMARKS.glob("*.md"))
SCRIPTS = sorted(BENCHMARKS.glob("*.py"))
COMMIT = re.compile(r"\b[0-9a-f]{7,40}\b")
DATE = re.compile(r"\b20\d\d-\d\d-\d\d\b")
PLACEHOLDER = re.compile(r"<[A-Za-z][^>]*>|\[--|\.\.\.")


def paragraphs_above_tables(lines: list[str]) -> list[tuple[int, str]]:
    """(line number, the paragraph above) for each table's first line."""
    found = []
    for i, line in enumerate(lines):
        if not line.startswith("|") or (i and lines[i - 1].startswith("|")):
            continue
        end = i - 1
        while end >= 0 and not lines[end].strip():
            end -= 1
        start = end
        while start > 0 and lines[start - 1].strip():
            start -= 1
        found.append((i + 1, " ".join(lines[start : end + 1])))
    return found


def commands(text: str) -> list[str]:
    """The lines of the page's code blocks and the backticked spans of its Source lines."""
    blocks = re.findall(r"^```[^\n]*\n(.*?)^```", text, re.MULTILINE | re.DOTALL)
    found = [line for block in blocks for line in block.splitlines()]
    for _, paragraph in paragraphs_above_tables(text.splitlines()):
        found += re.findall(r"`([^`]+)`", paragraph)
    return found


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_every_table_names_its_command_commit_date_and_machine(page):
    tables = paragraphs_above_tables(page.read_text(encoding="utf-8").splitlines())
    for line, paragraph in tables:
        where = f"{page.name}:{line}"
        assert paragraph.startswith("Source:"), f"{where}: no Source line above the table"
        assert "`" in paragraph or "above" in paragraph, f"{where}: no command"
        assert COMMIT.search(paragraph), f"{where}: no commit"
        assert DATE.search(paragraph), f"{where}: no date"
        assert "machine:" in paragraph, f"{where}: no machine"


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_a_documented_command_has_no_placeholder(page):
    found = [c for c in commands(page.read_text(encoding="utf-8")) if PLACEHOLDER.search(c)]
    assert not found, f"{page.name}: placeholders in {found}"


def test_the_source_lines_are_found():
    lines = ["text", "", "Source: `a`; abc1234; 2026-12-24; machine: x.", "", "| a |", "| b |"]
    assert paragraphs_above_tables(lines) == [(5, lines[2])]


@pytest.mark.parametrize("script", SCRIPTS, ids=lambda p: p.name)
def test_every_benchmark_script_prints_the_machine(script):
    assert "machine()" in script.read_text(encoding="utf-8"), script.name
