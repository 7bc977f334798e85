"""Hydra callbacks of ``chatemg-bench``: set a sweep up before its jobs, close it after.

Parallel jobs on one SQLite file race to create its schema and the experiment, so both are
created once in ``on_multirun_start``, which also fixes the sweep id every job tags its run
with (through an environment variable, which joblib and SLURM workers inherit). After the
sweep, failed jobs are counted from the tracking store and make the command exit non-zero,
and the sweep's report is written from its finished runs (``report.out``).
"""

from __future__ import annotations

import os
import sys
import uuid
from datetime import datetime
from pathlib import Path
from typing import Any

from hydra.experimental.callback import Callback
from mlflow.tracking import MlflowClient
from omegaconf import DictConfig

from chatemg.errors import ChatEMGError
from chatemg.tracking import ensure_experiment

SWEEP_ENV = "CHATEMG_SWEEP_ID"


def new_sweep_id() -> str:
    """Time-ordered and unique, even for two sweeps started in the same second."""
    return f"{datetime.now():%Y%m%d-%H%M%S}-{uuid.uuid4().hex[:6]}"


def sweep_id() -> str:
    """This process's sweep id: the multirun's (from the environment) or a new one."""
    if SWEEP_ENV not in os.environ:
        os.environ[SWEEP_ENV] = new_sweep_id()
    return os.environ[SWEEP_ENV]


class TrackingCallback(Callback):
    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        os.environ[SWEEP_ENV] = new_sweep_id()
        ensure_experiment(config.tracking.uri, config.tracking.experiment)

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
        reported = len(runs) > len(failed) and _write_report(config, sweep)
        print(f"browse the runs with: mlflow ui --backend-store-uri {uri}")
        if failed:
            print(f"failed: {', '.join(failed)}", file=sys.stderr)
        if failed or not reported:
            sys.exit(1)


def _write_report(config: DictConfig, sweep: str) -> bool:
    """The sweep's report in ``config.report.out``; a report error is one line, not a crash.

    The report stack (pandas tables, matplotlib) is imported here, when a sweep ends, not by
    every job that imports the app.
    """
    from chatemg.report.build import rebuild_command, write_report
    from chatemg.report.sweep import load_sweep

    uri, name, out = config.tracking.uri, config.tracking.experiment, Path(config.report.out)
    rebuild = rebuild_command(uri, name, sweep, out)
    try:
        extras = {"html": config.report.html, "run_figures": config.report.run_figures}
        path = write_report(load_sweep(uri, name, sweep), out, **extras)
    except ChatEMGError as exc:
        print(f"chatemg-bench: error: no report written: {exc}", file=sys.stderr)
        return False
    except Exception as exc:  # a report bug must not pass as a finished sweep with a report
        print(
            f"chatemg-bench: error: no report written ({type(exc).__name__}: {exc});"
            f" the runs are in MLflow, rebuild with: {rebuild}",
            file=sys.stderr,
        )
        return False
    print(f"report: {path}")
    return True
