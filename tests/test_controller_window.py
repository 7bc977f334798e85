"""The controller-window study runs end to end at a tiny size on simulated recordings: every
setting scored on the same onsets, the rule's choice among them, the same numbers twice."""

import json

from builders import load_benchmark

ARGV = ["--simulated", "1", "--classifiers", "lda", "--windows", "16,40", "--strides", "1,4"]
ARGV += ["--reject", "0,0.8", "--votes", "1,3"]


def test_the_study_writes_its_report_and_chooses_by_its_rule(tmp_path):
    study = load_benchmark("controller_window")
    assert study.main([*ARGV, "--out", str(tmp_path / "a")]) == 0
    numbers = json.loads((tmp_path / "a" / "report.json").read_text())
    rows = numbers["rows"]
    assert len(rows) == 2 * 1 * 2 * 2 * 2 * 2  # (simulated, all) x classifier x grid
    assert numbers["recordings"]["simulated"]["recordings"] == 3
    assert len({r["onsets"] for r in rows}) == 1 and rows[0]["onsets"] > 0  # the same onsets
    assert all(r["rejection_rate"] is None for r in rows if r["reject_below"] is None)
    pooled = [r for r in rows if r["dataset"] == study.POOLED]
    choice = numbers["choices"]["lda"]
    meeting = [r for r in pooled if r["onset_latency_ms"] < 300 and r["completion_rate"] >= 0.9]
    if choice["meets"]:
        best = max(r["balanced_accuracy"] for r in meeting)
        assert choice["chosen"]["balanced_accuracy"] == best
    else:
        assert not meeting and choice["miss_ms"] > 0
    markdown = (tmp_path / "a" / "report.md").read_text()
    first_screen = "\n".join(markdown.splitlines()[:20])
    for needed in ("## Findings", "](figures/pareto.png)", "**The rule.**", "git sha", "cores"):
        assert needed in first_screen
    assert (tmp_path / "a" / "figures" / "pareto.png").stat().st_size > 0
    assert (tmp_path / "a" / "figures" / "windows.png").stat().st_size > 0

    study.main([*ARGV, "--out", str(tmp_path / "b")])  # seeded: the same numbers again
    assert json.loads((tmp_path / "b" / "report.json").read_text())["rows"] == rows


def test_the_rule_names_the_fastest_setting_and_its_miss_when_none_is_fast_enough():
    study = load_benchmark("controller_window")

    def row(window, latency, accuracy, completion=1.0):
        return {
            "window": window, "stride": 1, "reject_below": None, "vote": 1,
            "onset_latency_ms": latency, "balanced_accuracy": accuracy,
            "completion_rate": completion,
        }  # fmt: skip

    rows = [row(25, 250, 0.70), row(50, 290, 0.75), row(100, 280, 0.9, 0.5), row(256, 900, 0.85)]
    choice = study.choose(rows, 300, 0.9)
    assert choice["chosen"]["window"] == 50 and choice["best"]["window"] == 100
    assert round(choice["cost_points"], 6) == 15.0  # best - chosen, in points
    slow = study.choose(rows, 200, 0.9)
    assert not slow["meets"] and slow["fastest"]["window"] == 25 and slow["miss_ms"] == 50
    assert [r["window"] for r in study.pareto(rows)] == [25, 100]
