"""Hydra callbacks of ``chatemg-bench``: set a sweep up before its jobs, close it after.

Parallel jobs on one SQLite file race to create its schema and the experiment, so both are
created once in ``on_multirun_start``, which also fixes the sweep id every job tags its run
with and opens the sweep's *parent run* (MLflow's convention for a multirun: its jobs are
child runs, ``mlflow.parentRunId``), both passed through environment variables, which joblib
and SLURM workers inherit. The parent holds the sweep's config and, at the end, its wall time,
run counts and report. After the sweep, failed jobs are counted from the tracking store and
make the command exit non-zero (the parent ends FAILED too), and the sweep's report is written
from its finished runs (``report.out``).

A multirun can *join* an earlier sweep instead of starting one (``CHATEMG_JOIN_SWEEP=<sweep
id>``): its jobs are tagged with that id, so one report holds both, e.g. the seeds of a costly
cell swept over more values than the cheap cells (Hydra's sweeper runs one product per
command). The joined sweep must exist in the experiment: a mistyped id would otherwise start a
sweep no report can find with the runs it was meant to join.
"""

from __future__ import annotations

import os
import shlex
import sys
import time
import uuid
from datetime import datetime
from pathlib import Path
from typing import Any

from hydra.experimental.callback import Callback
from mlflow.tracking import MlflowClient
from omegaconf import DictConfig, OmegaConf

from chatemg.errors import ChatEMGError
from chatemg.provenance import git_sha
from chatemg.tracking import JobRun, browse_line, ensure_experiment, source_tags, start_run

SWEEP_ENV = "CHATEMG_SWEEP_ID"
JOIN_ENV = "CHATEMG_JOIN_SWEEP"
PARENT_ENV = "CHATEMG_PARENT_RUN_ID"
SWEEP_PARENT_TAG = "sweep_parent"  # the parent's tag; jobs carry sweep_id (reports read them)


def new_sweep_id() -> str:
    """Time-ordered and unique, even for two sweeps started in the same second."""
    return f"{datetime.now():%Y%m%d-%H%M%S}-{uuid.uuid4().hex[:6]}"


def sweep_id() -> str:
    """This process's sweep id: the multirun's (from the environment) or a new one."""
    if SWEEP_ENV not in os.environ:
        os.environ[SWEEP_ENV] = new_sweep_id()
    return os.environ[SWEEP_ENV]


#: bench.yaml's ``sweep_id: ${chatemg_sweep_id:}``: whatever reads a job's sweep id (the app,
#: its tags) imports this module, so the resolver is there before the value is read.
OmegaConf.register_new_resolver("chatemg_sweep_id", sweep_id, replace=True)


def multirun_sweep_id(uri: str, experiment: str) -> str:
    """A new sweep id, or the one ``$CHATEMG_JOIN_SWEEP`` names if ``experiment`` has runs
    of it (else a :class:`ChatEMGError` naming the id)."""
    joined = os.environ.get(JOIN_ENV)
    if not joined:
        return new_sweep_id()
    client = MlflowClient(tracking_uri=uri)
    found = client.get_experiment_by_name(experiment)
    if (
        "'" in joined
        or found is None
        or not client.search_runs(
            [found.experiment_id], f"tags.sweep_id = '{joined}'", max_results=1
        )
    ):
        raise ChatEMGError(f"{JOIN_ENV}={joined}: experiment {experiment!r} has no such sweep")
    return joined


class TrackingCallback(Callback):
    def __init__(self) -> None:
        self.parent: JobRun | None = None
        self.started = time.perf_counter()

    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        uri, name = config.tracking.uri, config.tracking.experiment
        ensure_experiment(uri, name)
        try:
            sweep = os.environ[SWEEP_ENV] = multirun_sweep_id(uri, name)
        except ChatEMGError as exc:
            print(f"chatemg-bench: error: {exc}", file=sys.stderr)
            sys.exit(2)
        command = shlex.join(["chatemg-bench", *sys.argv[1:]])
        tags = {SWEEP_PARENT_TAG: sweep, "command": command, "git_sha": git_sha()}
        self.parent = start_run(uri, name, f"sweep/{sweep}", tags | source_tags("chatemg-bench"))
        os.environ[PARENT_ENV] = self.parent.run_id
        self.started = time.perf_counter()
        self.parent.log_params({"overrides": " ".join(sys.argv[1:]) or "(none)"})
        self.parent.log_text(OmegaConf.to_yaml(config, resolve=False), "config/sweep.yaml")

    def on_multirun_end(self, config: DictConfig, **kwargs: Any) -> None:
        uri, name = config.tracking.uri, config.tracking.experiment
        client = MlflowClient(tracking_uri=uri)
        experiment = client.get_experiment_by_name(name)
        runs = client.search_runs(
            [experiment.experiment_id],
            filter_string=f"tags.sweep_id = '{os.environ[SWEEP_ENV]}'",
            max_results=10000,
        )
        failed = [r.info.run_name for r in runs if r.info.status == "FAILED"]
        sweep = os.environ[SWEEP_ENV]
        print(f"sweep {sweep}: {len(runs) - len(failed)} runs finished, {len(failed)} failed")
        report = _write_report(config, sweep) if len(runs) > len(failed) else None
        print(browse_line(uri, name))
        if failed:
            print(f"failed: {', '.join(failed)}", file=sys.stderr)
        self._end_parent(len(runs) - len(failed), len(failed), report)
        if failed or report is None:
            sys.exit(1)

    def _end_parent(self, finished: int, failed: int, report: Path | None) -> None:
        """The parent's wall time, counts and report; FINISHED only if everything was."""
        if self.parent is None:
            return
        seconds = time.perf_counter() - self.started
        self.parent.log_metrics(
            {"wall_seconds": seconds, "runs_finished": finished, "runs_failed": failed}
        )
        if report is not None:
            folder = report.parent
            self.parent.client.log_artifacts(self.parent.run_id, str(folder), "report")
        self.parent.end("FINISHED" if not failed and report is not None else "FAILED")


def _write_report(config: DictConfig, sweep: str) -> Path | None:
    """The sweep's report in ``config.report.out`` (its path, None when it could not be
    written); a report error is one line, not a crash.

    The report stack (pandas tables, matplotlib) is imported here, when a sweep ends, not by
    every job that imports the app.
    """
    from chatemg.report.build import rebuild_command, write_report
    from chatemg.report.sweep import load_sweep

    uri, name, out = config.tracking.uri, config.tracking.experiment, Path(config.report.out)
    margin = config.report.margin / 100  # percentage points in the config
    rebuild = rebuild_command(uri, name, sweep, out, margin)
    try:
        extras = {"html": config.report.html, "run_figures": config.report.run_figures}
        extras |= {"margin": margin}
        path = write_report(load_sweep(uri, name, sweep), out, **extras)
    except ChatEMGError as exc:
        print(f"chatemg-bench: error: no report written: {exc}", file=sys.stderr)
        return None
    except Exception as exc:  # a report bug must not pass as a finished sweep with a report
        print(
            f"chatemg-bench: error: no report written ({type(exc).__name__}: {exc});"
            f" the runs are in MLflow, rebuild with: {rebuild}",
            file=sys.stderr,
        )
        return None
    print(f"report: {path}")
    return Path(path)
