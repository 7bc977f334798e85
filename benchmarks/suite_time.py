"""The default test suite's wall time at two commits, side by side on one machine.

Issue 52 asks that ``make test`` be no slower after the house was rebuilt than before it. The
suite grew in between (other issues' tests), so the total alone mixes the two: the script
also sums, per commit, the time of the tests both commits hold (same node id), which is the
like-for-like part. Each commit is checked out in a temporary worktree and its suite run as
``make test`` runs it (``pytest -n 2 --dist loadgroup``, the default marks), one commit after
the other, ``--rounds`` times in alternating order (A B, then B A, ...) so that a drift of the
machine's load does not fall on one side. Both run the same installed environment (this
checkout's ``.venv``) with ``PYTHONPATH`` set to the worktree's ``src``.

Prints the machine (CPU model, cores, load average), the commits, and per commit: wall seconds
of each round, tests passed / failed / skipped, and the common tests' summed seconds; then the
ratios after / before, as one JSON object (``--json``) or ``key: value`` lines; pytest's own
output goes to stderr.

    python benchmarks/suite_time.py --before 173e9e8 --after HEAD --json
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
#: How many of the common tests that slowed most the result lists.
MOST_CHANGED = 10
sys.path.insert(0, str(REPO / "src"))

from chatemg.provenance import machine, result_text  # noqa: E402


@dataclass(frozen=True)
class SuiteRun:
    """One run of the default suite: its wall time and each test's outcome and seconds."""

    wall_s: float
    seconds: dict[str, float]  # node id -> the test's seconds (setup, call and teardown)
    outcomes: dict[str, str]  # node id -> passed, failed or skipped


def read_junit(path: Path) -> tuple[dict[str, float], dict[str, str]]:
    """Per test case of a pytest junit XML file: its seconds and its outcome."""
    seconds: dict[str, float] = {}
    outcomes: dict[str, str] = {}
    for case in ET.parse(path).getroot().iter("testcase"):
        node = f"{case.get('classname')}::{case.get('name')}"
        seconds[node] = seconds.get(node, 0.0) + float(case.get("time") or 0.0)
        if case.find("failure") is not None or case.find("error") is not None:
            outcomes[node] = "failed"
        elif case.find("skipped") is not None:
            outcomes[node] = "skipped"
        else:
            outcomes[node] = "passed"
    return seconds, outcomes


def run_suite(tree: Path, junit: Path, data_dir: str | None) -> SuiteRun:
    """The default suite of the checkout at ``tree``, as ``make test`` runs it."""
    env = dict(os.environ, PYTHONPATH=str(tree / "src"))
    if data_dir:
        env["CHATEMG_DATA_DIR"] = data_dir
    command = [sys.executable, "-m", "pytest", "-n", "2", "--dist", "loadgroup", "-q"]
    start = time.perf_counter()
    subprocess.run(
        [*command, f"--junitxml={junit}"], cwd=tree, env=env, check=False, stdout=sys.stderr
    )
    wall = time.perf_counter() - start
    seconds, outcomes = read_junit(junit)
    return SuiteRun(wall, seconds, outcomes)


def summary(before: list[SuiteRun], after: list[SuiteRun]) -> dict[str, object]:
    """Both commits' walls, counts and common tests' seconds, and the ratios after / before."""
    common = set(before[0].seconds) & set(after[0].seconds)

    def side(runs: list[SuiteRun]) -> dict[str, object]:
        counts = {
            k: sum(v == k for v in runs[0].outcomes.values())
            for k in ("passed", "failed", "skipped")
        }
        return {
            "wall_s": [round(r.wall_s, 1) for r in runs],
            "wall_s_mean": round(sum(r.wall_s for r in runs) / len(runs), 1),
            "tests": counts,
            "common_tests_s_mean": round(
                sum(sum(r.seconds[n] for n in common) for r in runs) / len(runs), 1
            ),
        }

    a, b = side(before), side(after)

    def mean_seconds(runs: list[SuiteRun], node: str) -> float:
        return sum(r.seconds[node] for r in runs) / len(runs)

    change = {n: mean_seconds(after, n) - mean_seconds(before, n) for n in common}
    most = sorted(change, key=change.get, reverse=True)[:MOST_CHANGED]
    return {
        "before": a,
        "after": b,
        "common_tests": len(common),
        "wall_ratio_after_over_before": round(b["wall_s_mean"] / a["wall_s_mean"], 3),
        "common_tests_ratio_after_over_before": round(
            b["common_tests_s_mean"] / a["common_tests_s_mean"], 3
        ),
        # where the common tests' time went: the ones that slowed most, seconds before -> after
        "slowed_most": {
            n: [round(mean_seconds(before, n), 2), round(mean_seconds(after, n), 2)] for n in most
        },
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--before", required=True, help="the earlier commit")
    parser.add_argument("--after", default="HEAD", help="the later commit (default HEAD)")
    parser.add_argument(
        "--rounds", type=int, default=1, help="runs per commit, in alternating order"
    )
    parser.add_argument(
        "--data-dir", default=os.environ.get("CHATEMG_DATA_DIR"), help="CHATEMG_DATA_DIR for both"
    )
    parser.add_argument(
        "--json", action="store_true", help="one JSON object instead of key: value lines"
    )
    args = parser.parse_args(argv)
    shas = {
        side: subprocess.run(
            ["git", "rev-parse", "--short", ref],
            cwd=REPO,
            check=True,
            capture_output=True,
            text=True,
        ).stdout.strip()
        for side, ref in (("before", args.before), ("after", args.after))
    }
    found = {"machine": machine()}
    runs: dict[str, list[SuiteRun]] = {"before": [], "after": []}
    with tempfile.TemporaryDirectory(prefix="suite-time-") as scratch:
        trees = {side: Path(scratch) / side for side in shas}
        for side, sha in shas.items():
            subprocess.run(
                ["git", "worktree", "add", "--detach", str(trees[side]), sha],
                cwd=REPO,
                check=True,
                capture_output=True,
            )
        try:
            for round_ in range(args.rounds):
                order = ("before", "after") if round_ % 2 == 0 else ("after", "before")
                for side in order:
                    junit = Path(scratch) / f"{side}-{round_}.xml"
                    runs[side].append(run_suite(trees[side], junit, args.data_dir))
        finally:
            for tree in trees.values():
                subprocess.run(
                    ["git", "worktree", "remove", "--force", str(tree)],
                    cwd=REPO,
                    check=False,
                    capture_output=True,
                )
    found.update(
        command="python benchmarks/suite_time.py "
        + " ".join(argv if argv is not None else sys.argv[1:]),
        commits=shas,
        date=datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC"),
        rounds=args.rounds,
        **summary(runs["before"], runs["after"]),
        machine_after=machine(),
    )
    print(json.dumps(found) if args.json else result_text(found, 40))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
