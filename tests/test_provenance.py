"""The commit a number came from: a change of code marks it dirty, a sweep's own outputs do not."""

import subprocess

from chatemg.provenance import git_sha, machine, machine_line


def _git(repo, *args: str) -> str:
    return subprocess.run(
        ["git", *args], cwd=repo, check=True, capture_output=True, text=True
    ).stdout.strip()


def test_a_report_written_into_the_checkout_leaves_the_commit_clean(tmp_path):
    """A multirun writes its report into reports/ of the checkout; a multirun that joins the
    sweep afterwards runs the same code and must log the same commit (issue 35)."""
    (tmp_path / "src").mkdir()
    (tmp_path / "reports" / "public").mkdir(parents=True)
    (tmp_path / "src" / "code.py").write_text("x = 1\n")
    (tmp_path / "reports" / "public" / "report.md").write_text("old\n")
    _git(tmp_path, "init", "-q")
    _git(tmp_path, "add", "-A")
    _git(tmp_path, "-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "c")
    sha = _git(tmp_path, "rev-parse", "HEAD")
    where = tmp_path / "src"
    assert git_sha(where) == sha
    (tmp_path / "reports" / "public" / "report.md").write_text("regenerated\n")
    assert git_sha(where) == sha
    (tmp_path / "src" / "code.py").write_text("x = 2\n")
    assert git_sha(where) == f"{sha}-dirty"


def test_the_machine_names_its_cpu_cores_load_and_versions():
    found = machine()
    assert found["cpu"] and found["cores"] >= 1
    assert len(found["load_average"]) == 3 and all(v >= 0 for v in found["load_average"])
    assert found["python"].count(".") == 2 and found["torch"]
    line = machine_line(found)
    assert line.startswith("machine: ") and f"{found['cores']} cores" in line
