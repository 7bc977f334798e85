"""Where a number came from: the code version that produced it, the machine, and the job.

Every benchmark, run and report records the git commit of the code (with a ``-dirty`` mark
when the working tree had uncommitted changes), so a number can be traced to the code; every
script under ``benchmarks/`` also prints the machine it ran on (:func:`machine`), since a
time means little without the CPU and the load beside it; a run made by a SLURM job, and each
line of the generator store's log, name that job (:func:`job_label`).
"""

from __future__ import annotations

import os
import platform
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


def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo``'s first ``model name``, else the platform's
    processor string), or ``unknown``."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as info:
            for line in info:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def machine() -> dict[str, object]:
    """The machine a benchmark ran on: CPU model, logical cores, the 1/5/15-minute load
    averages at the call, Python's and the installed torch's versions."""
    try:
        torch = version("torch")
    except PackageNotFoundError:
        torch = None
    return {
        "cpu": cpu_model(),
        "cores": os.cpu_count(),
        "load_average": [round(v, 2) for v in os.getloadavg()],
        "python": platform.python_version(),
        "torch": torch,
        "platform": platform.platform(),
    }


def machine_line(found: dict[str, object] | None = None) -> str:
    """:func:`machine` in one line, for a benchmark's plain-text output."""
    m = machine() if found is None else found
    load = " / ".join(f"{v:.2f}" for v in m["load_average"])
    return (
        f"machine: {m['cpu']}, {m['cores']} cores, load {load} (1/5/15 min),"
        f" python {m['python']}, torch {m['torch']}"
    )


def result_text(result: dict[str, object], width: int) -> str:
    """A benchmark's result dict as plain text: one ``key: value`` line each, names
    right-aligned to ``width``, and its ``machine`` in one line at the end."""
    lines = [f"{key:>{width}}: {value}" for key, value in result.items()]
    return "\n".join([*lines, machine_line(result["machine"])])
