"""A sweep's results as MLflow recorded them: its FINISHED runs and their per-recording rows.

Reports never read anything but the tracking store: the runs' tags say what each cell is, the
``results/recordings.csv`` artifact holds one accuracy per intent-inferral recording, and the
metrics hold the generators' NRMSE. Everything a report shows is derived from this object;
:func:`run_scores` reads each run's score per recording the way every table pairs them.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections import defaultdict
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd
from mlflow.artifacts import download_artifacts
from mlflow.exceptions import MlflowException
from mlflow.tracking import MlflowClient

from chatemg.errors import ChatEMGError, TrackingError
from chatemg.report.display import Display, display_tags
from chatemg.tracking import check_reachable, first_line

RESULTS_ARTIFACT = "results/recordings.csv"
#: The protocol settings a report states, because experiments cut them to fit a machine
#: (the paper's: :mod:`chatemg.paper`).
SETTINGS = (
    "n_synthetic", "nrmse_windows", "quality_samples", "prompt_length", "window.length",
    "window.stride", "scenario.support_seconds", "scenario.query",
    "scenario.spec.max_infer_per_subject",
    "budget.generator_block_size",  # sweeps from before the generators' context = window.length
    "budget.generator_train.max_steps",
    "budget.generator_train.batch_size", "budget.transformer_epochs", "trainer.threads", "seed",
    "generator.model.name", "window.single_intent",
    "budget.generator_snapshot",  # a scaling sweep's snapshot step (chatemg.report.dose)
)  # fmt: skip
CELL_TAGS = ("dataset", "scenario", "method", "generator", "classifier")
#: Overrides that choose the cell itself (``cell``: a method with its generator, see
#: ``chatemg/conf/__init__.py``); any other override that differs between a sweep's runs (a
#: support budget, a temperature, an ablation point) makes a *variant*, reported in tables of
#: its own.
CELL_OVERRIDES = ("data", "scenario", "method", "generator", "cell", "classifier", "experiment")
#: Overrides that replicate a cell rather than vary it: runs differing only in these are the
#: same cell's seeds, averaged in its row (rows.py), never a variant of their own.
REPLICATE_OVERRIDES = ("seed",)
#: Override groups that say where a run is logged or reported and how it is launched, never
#: what it measures: a multirun that joins a sweep from another folder passes
#: ``tracking.uri``, and its runs are the same cells as the ones it joined.
BOOKKEEPING_OVERRIDES = ("tracking", "report", "hydra")


class ReportError(ChatEMGError):
    """The runs a report was asked for cannot make a report (named, with the reason)."""


@dataclass(frozen=True)
class Sweep:
    """One sweep's FINISHED runs (one row each) and their per-recording results; ``display``
    how the report shows their methods, generators and classifiers (by default read from the
    runs' display tags, :meth:`Display.of`)."""

    tracking_uri: str
    experiment: str
    sweep_id: str
    runs: pd.DataFrame  # run_id, run_name, CELL_TAGS, display tags, simulated, ..., metrics.*
    recordings: pd.DataFrame  # run_id, CELL_TAGS, subject, recording, accuracy, ...
    failed: tuple[str, ...]  # "<run name> (<status>)" of the sweep's runs that did not finish
    display: Display = field(default=None, compare=False)  # type: ignore[assignment]

    def __post_init__(self) -> None:
        if self.display is None:
            object.__setattr__(self, "display", Display.of(self.runs))

    @property
    def simulated(self) -> set[bool]:
        return set(self.runs["simulated"])


def load_sweep(tracking_uri: str, experiment: str, sweep_id: str | None = None) -> Sweep:
    """The sweep ``sweep_id`` of ``experiment`` (default: the most recently started one)."""
    os.environ.setdefault("MLFLOW_ENABLE_ARTIFACTS_PROGRESS_BAR", "false")  # one line per run
    try:
        check_reachable(tracking_uri)
    except TrackingError as exc:
        raise ReportError(str(exc)) from None
    client = MlflowClient(tracking_uri=tracking_uri)
    try:
        found = client.get_experiment_by_name(experiment)
    except MlflowException as exc:
        problem = first_line(exc)
        raise ReportError(f"tracking store {tracking_uri} cannot be read: {problem}") from None
    if found is None:
        names = sorted(e.name for e in client.search_experiments())
        raise ReportError(
            f"experiment {experiment!r} does not exist in {tracking_uri}"
            f" (it has: {', '.join(names) or 'none'})"
        )
    if sweep_id is not None and "'" in sweep_id:
        raise ReportError(f"sweep id {sweep_id!r} holds a quote; sweep ids never do")
    ids = [found.experiment_id]
    sweep_id = sweep_id or _latest_sweep(client, ids, experiment, tracking_uri)
    runs = client.search_runs(ids, f"tags.sweep_id = '{sweep_id}'", max_results=50000)
    if not runs:
        raise ReportError(f"experiment {experiment!r} has no sweep {sweep_id!r}")
    finished = [r for r in runs if r.info.status == "FINISHED"]
    if not finished:
        raise ReportError(
            f"sweep {sweep_id!r} has no FINISHED run ({len(runs)} run(s), none finished)"
        )
    table = pd.DataFrame([_run_row(r) for r in finished])
    table["variant"] = variants(
        [r.data.tags.get("overrides", "[]") for r in finished],
        [f"{r.data.tags.get('scenario', '')}/{r.data.tags.get('dataset', '')}" for r in finished],
    )
    table = table.sort_values(["variant", "run_name"])
    results = pd.concat([_recordings(r, tracking_uri) for r in finished], ignore_index=True)
    results = results.merge(table[["run_id", "variant"]], on="run_id")
    failed = tuple(
        sorted(f"{r.info.run_name} ({r.info.status})" for r in runs if r.info.status != "FINISHED")
    )
    return Sweep(tracking_uri, experiment, sweep_id, table.reset_index(drop=True), results, failed)


def variants(overrides: list[str], tables: list[str] | None = None) -> list[str]:
    """Per run, ``key=value`` of its non-cell overrides whose values vary across the runs
    (a seed excepted: runs differing only in it are one cell's replicates; and where a run was
    logged, :data:`BOOKKEEPING_OVERRIDES`). With ``tables`` (each run's scenario and dataset),
    only across the runs of one of them: an override that goes with the data (a CIIL half
    joined with ``scenario.query=same_recording``, as experiment=confirm_session's yaml sets
    it) varies nothing a table compares."""
    parsed = []
    for text in overrides:
        pairs = {}
        for item in json.loads(text):
            key, _, value = item.partition("=")
            key = key.lstrip("+~")
            if key in REPLICATE_OVERRIDES or key.split(".")[0] in BOOKKEEPING_OVERRIDES:
                continue
            if key.split(".")[0] not in CELL_OVERRIDES or "." in key:
                pairs[key] = value
        parsed.append(pairs)
    keys = sorted({k for pairs in parsed for k in pairs})
    groups = tables if tables is not None else [""] * len(parsed)
    values: dict[tuple[str, str], set[str | None]] = defaultdict(set)  # (key, table): values
    for pairs, group in zip(parsed, groups, strict=True):
        for k in keys:
            values[k, group].add(pairs.get(k))
    varying = [k for k in keys if any(len(values[k, g]) > 1 for g in groups)]
    return [", ".join(f"{k}={pairs.get(k, 'default')}" for k in varying) for pairs in parsed]


def _latest_sweep(client: MlflowClient, ids: list[str], experiment: str, uri: str) -> str:
    """The sweep id of the most recently started run that has one."""
    latest = client.search_runs(
        ids, "tags.sweep_id LIKE '%'", order_by=["attributes.start_time DESC"], max_results=1
    )
    if not latest:
        raise ReportError(f"experiment {experiment!r} in {uri} has no sweep's runs")
    return latest[0].data.tags["sweep_id"]


def _run_row(run) -> dict[str, object]:
    tags = run.data.tags
    return {
        "run_id": run.info.run_id,
        "run_name": run.info.run_name,
        **{tag: tags.get(tag, "") for tag in CELL_TAGS},
        **display_tags(tags),  # method_label, generator_order, ... (none on older runs)
        "simulated": tags.get("simulated") == "true",
        "git_sha": tags.get("git_sha", "unknown"),
        "command": tags.get("command", ""),
        "start_ms": run.info.start_time,
        "end_ms": run.info.end_time,
        "ablation_knob": tags.get("ablation_knob", ""),
        "ablation_value": tags.get("ablation_value", ""),
        "design": tags.get("design", ""),  # the study design it belongs to (report.design)
        **{f"params.{k}": run.data.params.get(k, "") for k in SETTINGS},
        **{f"metrics.{k}": v for k, v in run.data.metrics.items()},
    }


def _recordings(run, tracking_uri: str) -> pd.DataFrame:
    """The run's ``results/recordings.csv``, with the run's cell tags on every row."""
    with tempfile.TemporaryDirectory() as folder:
        try:
            path = download_artifacts(
                run_id=run.info.run_id,
                artifact_path=RESULTS_ARTIFACT,
                dst_path=folder,
                tracking_uri=tracking_uri,
            )
            table = pd.read_csv(path, dtype={"subject": str, "session": str, "condition": str})
        except (MlflowException, OSError) as exc:
            raise ReportError(
                f"run {run.info.run_name!r} ({run.info.run_id}) has no readable"
                f" {RESULTS_ARTIFACT}: {first_line(exc)}"
            ) from None
    if table.empty or "accuracy" not in table:
        raise ReportError(
            f"run {run.info.run_name!r} ({run.info.run_id}): {RESULTS_ARTIFACT} has no accuracies"
        )
    row = _run_row(run)
    return table.assign(run_id=run.info.run_id, **{t: row[t] for t in CELL_TAGS})


def download_figure(sweep: Sweep, run_id: str, artifact: str, folder: Path) -> Path | None:
    """A figure artifact of one run copied into ``folder`` (None if the run has none)."""
    try:
        return Path(
            download_artifacts(
                run_id=run_id, artifact_path=artifact, dst_path=str(folder),
                tracking_uri=sweep.tracking_uri,
            )
        )  # fmt: skip
    except (MlflowException, OSError):
        return None


# ---- the runs' scores per recording, as every table pairs them ----


def pairing_keys(results: pd.DataFrame) -> list[str]:
    """The columns naming one scored recording: its fold (where recorded) and its id."""
    return [c for c in ("fold", "recording") if c in results and results[c].notna().all()]


def run_scores(results: pd.DataFrame, metric: str) -> dict[str, pd.Series]:
    """Each run's ``metric`` per recording, indexed by subject and the pairing keys, so two
    runs' series align on the recordings both scored (recordings without it left out)."""
    keys = ["subject", *pairing_keys(results)]
    return {
        run_id: mine.dropna(subset=[metric]).set_index(keys)[metric]
        for run_id, mine in results.groupby("run_id")
    }


def mean_over_runs(scored: dict[str, pd.Series], run_ids: Iterable[str]) -> pd.Series:
    """The runs' scores per recording, averaged (a cell's seeds, a repeated control)."""
    return pd.concat([scored[r] for r in run_ids], axis=1).mean(axis=1)


def seed_column(runs: pd.DataFrame) -> pd.Series:
    """Each run's ``seed`` param, by run id ("" where a run did not log it: one seed)."""
    column = runs["params.seed"] if "params.seed" in runs else pd.Series("", index=runs.index)
    return pd.Series(column.to_numpy(), index=runs["run_id"].to_numpy())
