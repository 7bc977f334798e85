"""Where a number came from: the code version that produced it, and the job that ran it.

Every benchmark, run and report records the git commit of the code (with a ``-dirty`` mark
when the working tree had uncommitted changes), so a number can be traced to the code; a run
made by a SLURM job, and each line of the generator store's log, name that job
(:func:`job_label`).
"""

from __future__ import annotations

import os
import subprocess
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

_HERE = Path(__file__).resolve().parent


#: Outputs a sweep writes into the checkout itself (its report folder): changes there are no
#: change of the code, and a multirun that joins a sweep after it wrote its report must not
#: be marked dirty for it (issue 35: the public sweep's seeds 1-2 were).
OUTPUT_PATHS = ("reports",)


def git_sha(where: Path = _HERE) -> str:
    """The commit checked out at ``where``, ``<sha>-dirty`` if tracked files outside
    :data:`OUTPUT_PATHS` are modified, or ``unknown``."""
    try:
        sha = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=where, capture_output=True, text=True, check=True
        ).stdout.strip()
        outputs = [f":(top,exclude){path}" for path in OUTPUT_PATHS]
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no", "--", ":(top)", *outputs],
            cwd=where,
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return f"{sha}-dirty" if dirty else sha


def package_version() -> str:
    """The installed chatemg's version (what ``--version`` prints), or ``unknown`` when the
    package runs from a source tree that was never installed."""
    try:
        return version("chatemg")
    except PackageNotFoundError:
        return "unknown"


def job_label() -> str:
    """The job this process is: a SLURM array task ``<array job>_<task>`` (what ``scancel``
    and ``squeue`` name it by), a SLURM job's id, or outside a scheduler ``pid <pid>``."""
    array, task = os.environ.get("SLURM_ARRAY_JOB_ID"), os.environ.get("SLURM_ARRAY_TASK_ID")
    if array and task:
        return f"{array}_{task}"
    return os.environ.get("SLURM_JOB_ID") or f"pid {os.getpid()}"
