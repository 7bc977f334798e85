"""The suite-time benchmark reads pytest's junit file and compares the tests both commits hold."""

from builders import load_benchmark

JUNIT = """<?xml version="1.0" encoding="utf-8"?><testsuites><testsuite name="pytest">
<testcase classname="tests.test_a" name="test_one" time="1.5"/>
<testcase classname="tests.test_a" name="test_two" time="2.0"><skipped/></testcase>
<testcase classname="tests.test_b" name="test_three" time="4.0"><failure message="boom"/></testcase>
</testsuite></testsuites>"""


def test_the_junit_file_gives_each_test_its_seconds_and_outcome(tmp_path):
    path = tmp_path / "run.xml"
    path.write_text(JUNIT)
    seconds, outcomes = load_benchmark("suite_time").read_junit(path)
    assert seconds == {
        "tests.test_a::test_one": 1.5,
        "tests.test_a::test_two": 2.0,
        "tests.test_b::test_three": 4.0,
    }
    assert outcomes == {
        "tests.test_a::test_one": "passed",
        "tests.test_a::test_two": "skipped",
        "tests.test_b::test_three": "failed",
    }


def test_the_ratio_counts_only_the_tests_both_commits_hold():
    bench = load_benchmark("suite_time")
    before = bench.SuiteRun(10.0, {"a": 2.0, "b": 3.0}, {"a": "passed", "b": "passed"})
    after = bench.SuiteRun(
        15.0, {"a": 1.0, "b": 3.0, "new": 9.0}, {"a": "passed", "b": "passed", "new": "passed"}
    )
    found = bench.summary([before], [after])
    assert found["common_tests"] == 2
    assert (
        found["before"]["common_tests_s_mean"] == 5.0
        and found["after"]["common_tests_s_mean"] == 4.0
    )
    assert found["wall_ratio_after_over_before"] == 1.5
    assert found["common_tests_ratio_after_over_before"] == 0.8
    assert found["after"]["tests"] == {"passed": 3, "failed": 0, "skipped": 0}
    assert list(found["slowed_most"]) == ["b", "a"] and found["slowed_most"]["a"] == [2.0, 1.0]
