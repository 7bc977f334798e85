"""What benchmarks/cluster_check.sh asks of Python: free ports, the job to cancel, and the
checks of what the cluster left in the PostgreSQL-backed server, in SLURM and in the generator
store's log. Each check prints one JSON object (its findings) and exits 1 with one line saying
what is wrong. Run by the script with the check's venv; not a command of its own.

    python benchmarks/cluster_check.py ports 4
    python benchmarks/cluster_check.py cancel --store DIR --pid PID
    python benchmarks/cluster_check.py first --uri URI --sweep ID --cancelled cancel.json
    python benchmarks/cluster_check.py rerun --uri URI --sweep ID --cancelled cancel.json \\
        --first first.json --store DIR
    python benchmarks/cluster_check.py timeout --uri URI --sweep ID --slurm-log FILE
    python benchmarks/cluster_check.py lock --uri URI --sweep ID --store DIR
    python benchmarks/cluster_check.py summary FILE...
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path
from typing import Any

SIGTERM_ERROR = "terminated by signal SIGTERM"


class CheckFailed(Exception):
    """A finding that fails the check (one line)."""


def require(condition: bool, message: str) -> None:
    if not condition:
        raise CheckFailed(message)


def ports(count: int) -> list[int]:
    """``count`` distinct free TCP ports on the loopback (bound at once, then released)."""
    sockets = []
    try:
        for _ in range(count):
            s = socket.socket()
            s.bind(("127.0.0.1", 0))
            sockets.append(s)
        return [s.getsockname()[1] for s in sockets]
    finally:
        for s in sockets:
            s.close()


def smoke_job_count() -> int:
    """How many jobs the smoke sweep launches, read from its sweeper's grid."""
    from chatemg.config import compose_job

    count = 1
    for values in compose_job(["experiment=smoke"], with_hydra=True).hydra.sweeper.params.values():
        count *= len(str(values).split(","))
    return count


def store_log(store: Path) -> list[dict[str, Any]]:
    from chatemg.zoo import GeneratorStore

    return GeneratorStore(store).log()


def cancel(store: Path, pid: int, timeout: float) -> dict[str, Any]:
    """Wait for a job of the sweep (process ``pid``) to train a generator that has saved a
    checkpoint, then ``scancel`` that job: mid-training, with something to resume."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        log = store_log(store)
        trained = {line["key"] for line in log if line["event"] == "trained"}
        for line in log:
            if line["event"] != "training" or line["key"] in trained:
                continue
            checkpoint = store / ".training" / line["key"] / "last.ckpt"
            if checkpoint.is_file():
                subprocess.run(["scancel", line["job"]], check=True)
                return {"job": line["job"], "key": line["key"], "at": time.time()}
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            raise CheckFailed("the sweep ended before any generator saved a checkpoint") from None
        time.sleep(0.2)
    raise CheckFailed(f"no generator saved a checkpoint within {timeout:.0f} s")


def sweep_runs(uri: str, sweep: str) -> list[Any]:
    from mlflow.tracking import MlflowClient

    client = MlflowClient(tracking_uri=uri)
    experiment = client.get_experiment_by_name("chatemg")
    require(experiment is not None, f"{uri} has no experiment chatemg")
    return client.search_runs(
        [experiment.experiment_id], f"tags.sweep_id = '{sweep}'", max_results=1000
    )


def by_job(runs: list[Any], job: str) -> Any:
    found = [r for r in runs if r.data.tags.get("slurm_job") == job]
    require(len(found) == 1, f"{len(found)} runs carry slurm_job={job}")
    return found[0]


def first(uri: str, sweep: str, cancelled: dict[str, Any]) -> dict[str, Any]:
    """The smoke sweep with one job cancelled: that job's run FAILED with SIGTERM as its error,
    every other run FINISHED."""
    runs = sweep_runs(uri, sweep)
    expected = smoke_job_count()
    require(len(runs) == expected, f"sweep {sweep}: {len(runs)} runs, not {expected}")
    run = by_job(runs, cancelled["job"])
    require(run.info.status == "FAILED", f"the cancelled job's run is {run.info.status}")
    error = run.data.tags.get("error", "")
    require(SIGTERM_ERROR in error, f"the cancelled job's run has error {error!r}")
    statuses = Counter(r.info.status for r in runs)
    require(statuses["FINISHED"] == expected - 1, f"sweep {sweep}: {dict(statuses)}")
    return {
        "sweep": sweep,
        "runs": len(runs),
        "statuses": dict(statuses),
        "cancelled": {
            "slurm_job": cancelled["job"],
            "run_id": run.info.run_id,
            "run": run.info.run_name,
            "status": run.info.status,
            "error": error,
        },
        "run_ids": sorted(r.info.run_id for r in runs),
    }


def rerun(
    uri: str, sweep: str, cancelled: dict[str, Any], before: dict[str, Any], store: Path
) -> dict[str, Any]:
    """The same sweep run again, joined: the same runs, all FINISHED, the cancelled one resumed
    (attempt 2, the SIGTERM kept as its first attempt's error); the report from the server
    holds every cell once; the generator the cancelled job was training resumed from its
    checkpoint (the store's log)."""
    from chatemg.report.sweep import load_sweep

    runs = sweep_runs(uri, sweep)
    require(sorted(r.info.run_id for r in runs) == before["run_ids"], "the runs changed")
    statuses = Counter(r.info.status for r in runs)
    require(set(statuses) == {"FINISHED"}, f"sweep {sweep}: {dict(statuses)}")
    run = next(r for r in runs if r.info.run_id == before["cancelled"]["run_id"])
    tags = run.data.tags
    require(tags.get("attempt") == "2", f"the resumed run's attempt is {tags.get('attempt')}")
    require(SIGTERM_ERROR in tags.get("error_attempt_1", ""), "the first attempt's error is gone")
    report = load_sweep(uri, "chatemg", sweep)
    names = list(report.runs["run_name"])
    require(len(names) == len(runs) == len(set(names)), f"the report holds {len(names)} rows")
    require(not report.failed, f"the report lists runs that did not finish: {report.failed}")
    log = [line for line in store_log(store) if line["key"] == cancelled["key"]]
    trained = [line for line in log if line["event"] == "trained"]
    require(len(trained) == 1, f"the cancelled job's generator was trained {len(trained)} times")
    resumed = trained[0].get("resumed_from_step")
    interrupted = trained[0]["job"] != cancelled["job"]
    if interrupted:  # the cancel landed mid-training: the next job resumed the checkpoint
        require(resumed is not None, "the interrupted training did not resume its checkpoint")
    return {
        "runs_finished": statuses["FINISHED"],
        "report_rows": len(names),
        "report_cells_once": True,
        "resumed_run": {
            "run_id": run.info.run_id,
            "status": run.info.status,
            "attempt": tags["attempt"],
            "error_attempt_1": tags["error_attempt_1"],
            "slurm_job": tags.get("slurm_job"),
        },
        "cancelled_generator": {
            "key": cancelled["key"],
            "trained_by": trained[0]["job"],
            "resumed_from_step": resumed,
            "steps": trained[0].get("steps"),
            "events": [f"{line['job']}: {line['event']}" for line in log],
        },
    }


def timeout(uri: str, sweep: str, slurm_log: Path) -> dict[str, Any]:
    """A job past its time limit: SLURM says so, and its run ended FAILED with SIGTERM."""
    (run,) = sweep_runs(uri, sweep)
    error = run.data.tags.get("error", "")
    require(run.info.status == "FAILED", f"the timed-out job's run is {run.info.status}")
    require(SIGTERM_ERROR in error, f"the timed-out job's run has error {error!r}")
    job = run.data.tags.get("slurm_job", "")
    # slurmctld names an array task JobId=<array job>_<task>(<its own id>)
    said = [
        line.split("] ", 1)[-1]
        for line in slurm_log.read_text().splitlines()
        if "Time limit exhausted" in line and (f"JobId={job}(" in line or f"JobId={job} " in line)
    ]
    if not said:  # still in slurmctld's memory (MinJobAge): its state says it
        shown = subprocess.run(["scontrol", "-o", "show", "job", job], capture_output=True)
        said = [w for w in shown.stdout.decode().split() if w == "JobState=TIMEOUT"]
    require(bool(said), f"SLURM did not stop job {job} for its time limit")
    seconds = (run.info.end_time - run.info.start_time) / 1000
    return {
        "slurm_job": job,
        "slurm": said[-1],
        "run_id": run.info.run_id,
        "status": run.info.status,
        "error": error,
        "run_seconds": round(seconds, 1),
    }


def lock(uri: str, sweep: str, store: Path) -> dict[str, Any]:
    """Two SLURM jobs that need the same generators, started together on an empty store: each
    generator trained once, by one of them; the other found it busy or waited, then loaded it."""
    runs = sweep_runs(uri, sweep)
    require(len(runs) == 2, f"the store sweep has {len(runs)} runs")
    require({r.info.status for r in runs} == {"FINISHED"}, "a store sweep's run did not finish")
    jobs = {r.data.tags["slurm_job"] for r in runs}
    log = store_log(store)
    keys = sorted({line["key"] for line in log})
    per_key = {}
    for key in keys:
        lines = [line for line in log if line["key"] == key]
        trained = [line["job"] for line in lines if line["event"] == "trained"]
        loaded = [line for line in lines if line["event"] == "loaded"]
        require(len(trained) == 1, f"generator {key} was trained {len(trained)} times")
        others = jobs - set(trained)
        require({line["job"] for line in loaded} >= others, f"{key}: not loaded by {others}")
        per_key[key] = {
            "trained_by": trained[0],
            "loaded_by": sorted({line["job"] for line in loaded}),
            "busy_for": sorted({line["job"] for line in lines if line["event"] == "busy"}),
            "waited_s": max(line.get("waited_s", 0) for line in loaded),
        }
    require(len({p["trained_by"] for p in per_key.values()}) == 2, "one job trained them all")
    trained_metric = sum(r.data.metrics.get("generators_trained", 0) for r in runs)
    reused_metric = sum(r.data.metrics.get("generators_reused", 0) for r in runs)
    require(trained_metric == len(keys), f"the runs count {trained_metric} trainings")
    return {
        "jobs": sorted(jobs),
        "generators": len(keys),
        "trainings": sum(1 for line in log if line["event"] == "trained"),
        "loads": sum(1 for line in log if line["event"] == "loaded"),
        "busy": sum(1 for line in log if line["event"] == "busy"),
        "runs_generators_trained": trained_metric,
        "runs_generators_reused": reused_metric,
        "by_generator": per_key,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="what", required=True)
    sub.add_parser("ports").add_argument("count", type=int)
    p = sub.add_parser("cancel")
    p.add_argument("--store", type=Path, required=True)
    p.add_argument("--pid", type=int, required=True)
    p.add_argument("--timeout", type=float, default=900)
    for name in ("first", "rerun", "timeout", "lock"):
        p = sub.add_parser(name)
        p.add_argument("--uri", required=True)
        p.add_argument("--sweep", required=True)
        p.add_argument("--cancelled", type=Path)
        p.add_argument("--first", type=Path)
        p.add_argument("--store", type=Path)
        p.add_argument("--slurm-log", type=Path)
    sub.add_parser("summary").add_argument("files", type=Path, nargs="+")
    args = parser.parse_args(argv)
    try:
        if args.what == "ports":
            print(" ".join(str(p) for p in ports(args.count)))
            return 0
        if args.what == "summary":
            from chatemg.provenance import git_sha, machine

            merged = {f.stem: json.loads(f.read_text()) for f in args.files}
            print(json.dumps({**merged, "commit": git_sha(), "machine": machine()}))
            return 0
        if args.what == "cancel":
            found = cancel(args.store, args.pid, args.timeout)
        elif args.what == "first":
            found = first(args.uri, args.sweep, json.loads(args.cancelled.read_text()))
        elif args.what == "rerun":
            found = rerun(
                args.uri, args.sweep, json.loads(args.cancelled.read_text()),
                json.loads(args.first.read_text()), args.store,
            )  # fmt: skip
        elif args.what == "timeout":
            found = timeout(args.uri, args.sweep, args.slurm_log)
        else:
            found = lock(args.uri, args.sweep, args.store)
    except CheckFailed as exc:
        print(f"cluster check: {args.what}: {exc}", file=sys.stderr)
        return 1
    print(json.dumps(found))
    return 0


if __name__ == "__main__":
    sys.exit(main())
