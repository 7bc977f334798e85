"""A confirmatory sweep's report decides the families its design fixed (issue 47).

Hand-made runs over 18 and 21 subjects on two disjoint tables, tagged with design=confirm as
experiment=confirm tags them: the primary family has a row per classifier and table and a
pooled row per classifier over all 39 subjects, each with its floors and mde_80, and reaches
"hurts" and "equivalent" both; the secondary family stands apart; the first screen shows it.
"""

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from chatemg.cli.report import main as report_main
from chatemg.report.design import load_design
from chatemg.report.sweep import ReportError
from test_report import log_run, store  # noqa: F401  (fixtures)

DESIGN = ("report.design=confirm",)
ROOT = Path(__file__).resolve().parents[1]


def accuracies(prefix: str, n: int, seed: int) -> dict[str, list[float]]:
    rng = np.random.default_rng(seed)
    return {f"{prefix}{i:02d}": list(rng.uniform(0.6, 0.9, 2)) for i in range(n)}


def plus(base: dict[str, list[float]], shift: float, spread: float, seed: int):
    rng = np.random.default_rng(seed)
    return {s: [a + shift + rng.normal(0, spread) for a in v] for s, v in base.items()}


def test_the_primary_family_decides_both_ways_with_its_floors_and_power(
    log_run,  # noqa: F811
    store,  # noqa: F811
    tmp_path,
):
    tables = (("condition", "m", 18, 1), ("session", "c", 21, 2))
    for scenario, prefix, n, seed in tables:
        control = accuracies(prefix, n, seed)
        runs = (
            ("lda", "self_balanced", "none", control),
            ("lda", "synthetic", "chatemg", plus(control, -0.05, 0.01, seed)),  # hurts
            ("lda", "synthetic", "jitter", plus(control, -0.01, 0.01, seed + 10)),
            ("rf", "self_balanced", "none", control),
            ("rf", "synthetic", "chatemg", plus(control, 0.0, 0.002, seed + 20)),  # equivalent
            ("rf", "synthetic", "jitter", control),
        )
        for classifier, method, generator, values in runs:
            log_run(
                "s1", method=method, classifier=classifier, generator=generator,
                accuracies=values, scenario=scenario, overrides=DESIGN,
            )  # fmt: skip
    out = tmp_path / "r"
    assert report_main(["--tracking-uri", store, "--out", str(out)]) == 0
    numbers = json.loads((out / "report.json").read_text())
    summary = numbers["summary"]
    assert numbers["design"]["name"] == "confirm"
    assert [(r["classifier"], r["where"], r["n_subjects"]) for r in summary] == [
        ("lda", "condition/simulated", 18), ("lda", "session/simulated", 21),
        ("lda", "pooled", 39), ("rf", "condition/simulated", 18),
        ("rf", "session/simulated", 21), ("rf", "pooled", 39),
    ]  # fmt: skip
    assert {r["members"] for r in summary} == {6}
    for row in summary:
        assert row["floor_directional"] < 0.05 and row["floor_equivalence"] < 0.05
        assert row["mde_80"] > 0 and row["power"] == "decided"
    assert [r["verdict"] for r in summary] == ["hurts"] * 3 + ["equivalent"] * 3
    assert summary[2]["subjects_below"] == 39 and summary[2]["ci_high"] < 0
    secondary = numbers["secondary"]
    assert {r["contrast"] for r in secondary} == {"ChatEMG - Jitter"}
    assert {r["where"] for r in secondary} == {"condition/simulated", "session/simulated"}
    assert {r["members"] for r in secondary} == {4}
    first = " ".join(" ".join((out / "report.md").read_text().splitlines()[:40]).split())
    assert "ChatEMG - Self (balanced), primary family: 3 hurts, 3 equivalent of 6 rows" in first
    assert "registered in commit" in first and "figures/primary.png" in first
    assert "The secondary family" in (out / "report.md").read_text()


def test_an_inconclusive_row_short_of_power_says_by_how_much(
    log_run,  # noqa: F811
    store,  # noqa: F811
    tmp_path,
):
    control = accuracies("m", 18, 5)
    noisy = plus(control, -0.01, 0.08, 6)
    for method, generator, values in (
        ("self_balanced", "none", control), ("synthetic", "chatemg", noisy),
    ):  # fmt: skip
        log_run("s1", method=method, classifier="lda", generator=generator, accuracies=values,
                overrides=DESIGN)  # fmt: skip
    out = tmp_path / "r"
    assert report_main(["--tracking-uri", store, "--out", str(out)]) == 0
    (row,) = json.loads((out / "report.json").read_text())["summary"]
    assert row["verdict"] == "inconclusive" and row["power"] == "underpowered"
    assert row["shortfall"] == pytest.approx(row["mde_80"] - abs(row["estimate"]))
    assert "Underpowered (1)" in (out / "report.md").read_text()


def test_a_design_that_does_not_exist_is_named():
    with pytest.raises(ReportError, match=r"no file conf/designs/nope\.yaml"):
        load_design("nope")
    assert load_design("confirm").families["primary"][0].name == "ChatEMG - Self (balanced)"


def test_where_there_is_room_the_report_says_how_much_the_generator_takes(
    log_run,  # noqa: F811
    store,  # noqa: F811
    tmp_path,
):
    control = accuracies("m", 18, 7)
    for method, generator, values in (
        ("self_balanced", "none", control),
        ("oracle", "none", plus(control, 0.05, 0.005, 8)),
        ("synthetic", "chatemg", plus(control, 0.025, 0.005, 9)),
    ):
        log_run("s1", method=method, classifier="rf", generator=generator, accuracies=values,
                overrides=DESIGN)  # fmt: skip
    out = tmp_path / "r"
    assert report_main(["--tracking-uri", store, "--out", str(out)]) == 0
    numbers = json.loads((out / "report.json").read_text())
    (share,) = numbers["headroom_share"]
    assert share["room"] and share["headroom_low"] > 0 and share["n_subjects"] == 18
    assert share["share_low"] < share["share"] < share["share_high"]
    assert share["share"] == pytest.approx(0.5, abs=0.1)
    first = " ".join(" ".join((out / "report.md").read_text().splitlines()[:40]).split())
    assert "Headroom (Oracle (real) - Self (balanced), points, exploratory): RF" in first
    assert f"ChatEMG takes {share['share']:.2f}" in first


def _git(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(["git", "-C", str(ROOT), *args], capture_output=True, text=True)


def test_the_design_was_registered_before_the_runs_of_its_report():
    """Issue 47: docs/method.md's confirmatory section is in a commit earlier than the one
    that ran reports/confirm, and the report names both."""
    if shutil.which("git") is None or _git("rev-parse", "HEAD").returncode != 0:
        pytest.skip("no git history to check the registration against")
    design = load_design("confirm")
    registered = _git("show", f"{design.registered}:docs/method.md")
    assert registered.returncode == 0, registered.stderr
    assert "## 11. The confirmatory study" in registered.stdout
    report = ROOT / "reports" / "confirm" / "report.json"
    if not report.exists():
        pytest.skip("reports/confirm is not built yet")
    numbers = json.loads(report.read_text())
    (runs,) = numbers["commits"]
    assert numbers["design"]["registered"] == design.registered and runs != design.registered
    assert _git("merge-base", "--is-ancestor", design.registered, runs).returncode == 0


def test_a_family_of_two_contrasts_tallies_each_apart():
    """experiment=families' primary family holds two generators' contrasts: one tally over
    both would mix them, so the sentence gives each its own, and names the contrast of a row
    short of power."""
    from chatemg.report.confirmatory import sentences
    from chatemg.report.design import DecidedRow
    from chatemg.report.display import Display

    def row(contrast: str, verdict: str, power: str, shortfall: float | None) -> DecidedRow:
        return DecidedRow(
            family="primary", contrast=contrast, metric="accuracy", classifier="lda",
            where="condition/myoarmband", tables=("t",), n_subjects=18, minuend=0.9,
            subtrahend=0.9, estimate=-0.01, ci_low=-0.03, ci_high=0.01, ci_level=0.95,
            subjects_above=5, subjects_below=13, p_two_sided=0.2, p_equivalence=0.3,
            p_holm=0.4, p_equivalence_holm=0.5, members=2, floor_directional=1e-4,
            floor_equivalence=1e-4, mde_80=0.05, verdict=verdict, power=power,
            shortfall=shortfall, margin=0.02,
        )  # fmt: skip

    rows = [
        row("ChatEMG (joint) - Self (balanced)", "hurts", "decided", None),
        row("Flow matching - Self (balanced)", "inconclusive", "underpowered", 0.04),
    ]
    first, short = sentences(rows, Display({}))[:2]
    assert first == (
        "Primary family, 2 rows, 1 decided: ChatEMG (joint) - Self (balanced) 1 hurts of 1;"
        " Flow matching - Self (balanced) 1 inconclusive of 1."
    )
    assert short.startswith("Underpowered (1): Flow matching - Self (balanced), LDA condition")
    one = sentences(rows[:1], Display({}))[0]
    assert one == "ChatEMG (joint) - Self (balanced), primary family: 1 hurts of 1 rows; 1 decided."
