"""MLflow bookkeeping for benchmark jobs: one run per job, ended FINISHED or FAILED.

Everything goes through ``MlflowClient`` with the run id, as Lightning's ``MLFlowLogger``
does, so the generators' training curves land in the job's own run and no fluent call opens a
second one. The experiment (and a SQLite database's schema) is created once, before parallel
jobs start, by :func:`ensure_experiment`; artifacts of a SQLite store live beside the database.

What the MLflow UI reads is set the standard way: the experiment's kind, the source tags
(``mlflow.source.*``), a sweep's parent run (``mlflow.parentRunId``) and the data each job used
(:meth:`JobRun.log_datasets`). MLflow 3.18's UI opens an experiment on its GenAI page whatever
its kind, so every address a command prints names the runs view itself (:func:`runs_url`).
"""

from __future__ import annotations

import getpass
import os
import traceback
import urllib.error
import urllib.request
from collections.abc import Iterator, Mapping
from contextlib import contextmanager, suppress
from pathlib import Path
from typing import Any

from lightning.pytorch.loggers import MLFlowLogger
from mlflow.entities import Dataset, DatasetInput, InputTag, Metric, Param, RunTag
from mlflow.exceptions import MlflowException
from mlflow.tracking import MlflowClient
from sqlalchemy.exc import IntegrityError

from chatemg.errors import TrackingError
from chatemg.provenance import git_sha

#: The measures of ``chatemg.generators.scoring.fidelity`` a synthetic job logs per intent (fields
#: of :class:`chatemg.synthesis.Quality`, metrics ``fidelity/<name>/<intent>``): the memory, size
#: and spread of the generated one-step changes beside the real ones, and what is lost across
#: channels: how the changes of one step correlate across channels, the step size ratio, the
#: reversion ten steps on (lag-10 autocorrelation of changes) and the burst rate.
#: ``benchmarks/generator_quality.py`` prints them all.
FIDELITY_FIELDS = (
    "ac1_changes", "ac1_changes_real", "step_size", "step_size_real", "std", "std_real",
    "ks_changes", "corr_distance", "cross_corr_changes", "cross_corr_changes_real",
    "step_size_ratio", "ac10_changes", "ac10_changes_real", "burst_rate", "burst_rate_real",
)  # fmt: skip

#: What a synthetic job logs per intent as ``<metric>/<intent>``: each field of
#: :class:`chatemg.synthesis.Quality` and its metric name (the report reads them back).
QUALITY_METRICS = {
    "nll": "nll", "nll_floor": "nll_floor", "energy_score": "energy",
    "energy_score_persistence": "energy_persistence",
    "energy_score_random_walk": "energy_random_walk", "energy_score_nearest": "energy_nearest",
    "nrmse": "nrmse", "nrmse_persistence": "nrmse_persistence",
    "nll_floor_momentum": "nll_floor_momentum", "energy_score_real": "energy_real",
    **{name: f"fidelity/{name}" for name in FIDELITY_FIELDS},
}  # fmt: skip

#: What a synthetic job logs per intent as ``<metric>/<intent>`` from the discriminative score,
#: scored once on all the cell's recordings (``chatemg.synthesis.DiscriminativeQuality``): the
#: generator's accuracy and its 95 % interval, the floor (two halves of the real windows) and
#: the trivial generators' accuracies (the report reads them back).
DISCRIMINATIVE_METRICS = (
    "discriminative_accuracy", "discriminative_ci_low", "discriminative_ci_high",
    "discriminative_floor", "discriminative_accuracy_persistence",
    "discriminative_accuracy_random_walk",
)  # fmt: skip
#: The per-recording controls of the synthetic method (``results/recordings.csv`` columns)
#: logged as metrics, subjects averaged first: train on N synthetic windows, on N real support
#: windows and (oracle split only) on N held-out real windows, test on real; on all query
#: windows, then on the single-intent ones (the report reads them back).
CONTROLS = ("tstr", "trtr", "tstr_real", "tstr_pure", "trtr_pure", "tstr_real_pure")
#: The ``generator`` tag of a run whose method takes no generator (reports tell the rows that
#: show a generator by it).
NO_GENERATOR = "none"

#: Tries to log a run's datasets (a parallel job may insert the same dataset at once).
DATASET_ATTEMPTS = 3
#: The experiment's kind (training runs, not GenAI); 3.18's UI does not open on it, see RUNS_VIEW.
EXPERIMENT_KIND = ("mlflow.experimentKind", "custom_model_development")
PARENT_TAG = "mlflow.parentRunId"
DATA_CONTEXT_TAG = "mlflow.data.context"  # "training" / "evaluation", as mlflow.log_input sets

MAX_BATCH = 100  # MLflow accepts at most 100 params per log_batch call
MAX_PARAM_LENGTH = 6000

#: What ``mlflow ui`` serves a SQLite store on by default.
UI_ADDRESS = "http://127.0.0.1:5000"
#: The query that opens an experiment on its runs table (parent runs, datasets, models): without
#: it MLflow 3.18's UI opens on the GenAI "send your first trace" page.
RUNS_VIEW = "workflowType=machine_learning"


def runs_url(uri: str, experiment_id: str, run_id: str | None = None) -> str:
    """The MLflow UI's runs table of an experiment (or one run's page) of the store ``uri``.

    A server's URI is its UI's address; a SQLite store is browsed through ``mlflow ui``.
    """
    base = uri.rstrip("/") if uri.startswith(("http://", "https://")) else UI_ADDRESS
    page = f"experiments/{experiment_id}" + (f"/runs/{run_id}" if run_id else "")
    return f"{base}/#/{page}?{RUNS_VIEW}"


def browse_line(uri: str, experiment: str, run_id: str | None = None) -> str:
    """The line a command prints to point a person at its runs (or run) in the MLflow UI."""
    what = "the run" if run_id else "the runs"
    found = MlflowClient(tracking_uri=uri).get_experiment_by_name(experiment)
    if found is None:  # nothing logged there yet: the UI's home page still lists experiments
        return f"browse {what} with: mlflow ui --backend-store-uri {uri}"
    url = runs_url(uri, found.experiment_id, run_id)
    if uri.startswith(("http://", "https://")):
        return f"browse {what} at {url}"
    return f"browse {what} with: mlflow ui --backend-store-uri {uri}, then open {url}"


def artifact_root(uri: str) -> str | None:
    """``<db folder>/mlartifacts`` for a SQLite store, the server's default otherwise."""
    prefix = "sqlite:///"
    if uri.startswith(prefix):
        return str((Path(uri[len(prefix) :]).resolve().parent / "mlartifacts").as_uri())
    return None


def portable_uri(uri: str, base: Path | None = None) -> str:
    """``uri`` as another person can use it: a SQLite file relative to ``base`` (default: the
    current folder, where the command was launched), a server URL unchanged.

    Reports and rebuild commands are committed and read elsewhere; an absolute database path
    names a home or machine folder nobody else has.
    """
    prefix = "sqlite:///"
    if not uri.startswith(prefix) or not Path(uri[len(prefix) :]).is_absolute():
        return uri
    return prefix + os.path.relpath(uri[len(prefix) :], base or Path.cwd())


def check_reachable(uri: str, timeout: float = 5.0) -> None:
    """Fail in seconds, not after MLflow's minutes of retries, when a server is not there."""
    if not uri.startswith(("http://", "https://")):
        return
    try:
        urllib.request.urlopen(f"{uri.rstrip('/')}/health", timeout=timeout).close()
    except urllib.error.HTTPError:
        return  # something answered: MLflow itself reports what is wrong with it
    except (urllib.error.URLError, OSError) as exc:
        reason = getattr(exc, "reason", exc)
        raise TrackingError(
            f"tracking server {uri} is unreachable ({reason}); start it (mlflow server"
            " --host ... --port ...) or point MLFLOW_TRACKING_URI elsewhere"
        ) from None


def ensure_experiment(uri: str, name: str) -> str:
    """The id of experiment ``name`` in the store at ``uri``, created if missing."""
    if uri.startswith(("file:", "./", "/")) or "://" not in uri:
        raise TrackingError(
            f"tracking URI {uri!r} is a file store, which MLflow no longer supports; use"
            " sqlite:///path/to/mlflow.db or http://host:port"
        )
    check_reachable(uri)
    client = MlflowClient(tracking_uri=uri)
    try:
        experiment = client.get_experiment_by_name(name)
        if experiment is None:
            with suppress(MlflowException):  # raised when a parallel job created it meanwhile
                client.create_experiment(name, artifact_location=artifact_root(uri))
            experiment = client.get_experiment_by_name(name)
            if experiment is None:
                raise MlflowException(f"experiment {name!r} could not be created")
        kind, value = EXPERIMENT_KIND
        if kind not in experiment.tags:
            client.set_experiment_tag(experiment.experiment_id, kind, value)
        return experiment.experiment_id
    except MlflowException as exc:
        raise TrackingError(f"tracking store {uri} cannot be used: {first_line(exc)}") from None


def source_tags(entry_point: str) -> dict[str, str]:
    """MLflow's standard source tags (the UI's Source and Version columns) for a command.

    The commit is the checked-out one; whether the tree was dirty stays in our ``git_sha``.
    """
    tags = {"mlflow.source.name": entry_point, "mlflow.source.type": "LOCAL"}
    tags["mlflow.user"] = getpass.getuser()
    sha = git_sha()
    if sha != "unknown":
        tags["mlflow.source.git.commit"] = sha.removesuffix("-dirty")
    return tags


def first_line(exc: BaseException) -> str:
    """An exception as one line: MLflow's messages run to tracebacks and JSON bodies."""
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


def flatten(tree: Mapping[str, Any], prefix: str = "") -> dict[str, str]:
    """Nested config -> ``{"a.b.c": "value"}``, values as MLflow params (strings)."""
    flat: dict[str, str] = {}
    for key, value in tree.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            flat.update(flatten(value, f"{name}."))
        else:
            flat[name] = str(value)[:MAX_PARAM_LENGTH]
    return flat


#: A resumed run's attempt (2 for the first resumption), and where each earlier attempt's
#: ``error`` tag moves to (``error_attempt_<n>``)
ATTEMPT_TAG = "attempt"


class JobRun:
    """A started MLflow run with the few calls a benchmark job needs.

    ``logged_params``: what an earlier attempt of a resumed run logged (:func:`start_run`);
    MLflow refuses to change a param, so those are not logged again, and any whose value
    differs now is named in a ``params_changed`` tag instead.
    """

    def __init__(
        self,
        client: MlflowClient,
        run_id: str,
        uri: str,
        logged_params: Mapping[str, str] | None = None,
    ) -> None:
        self.client, self.run_id, self.uri = client, run_id, uri
        self.logged_params = dict(logged_params or {})

    def log_params(self, params: Mapping[str, str]) -> None:
        known = self.logged_params
        changed = sorted(k for k, v in params.items() if k in known and known[k] != v)
        if changed:
            self.set_tags({"params_changed": ", ".join(changed)[:MAX_PARAM_LENGTH]})
        items = [Param(k, v) for k, v in params.items() if k not in known]
        for i in range(0, len(items), MAX_BATCH):
            self.client.log_batch(self.run_id, params=items[i : i + MAX_BATCH])

    def log_metrics(self, metrics: Mapping[str, float], step: int = 0) -> None:
        items = [Metric(k, float(v), 0, step) for k, v in metrics.items()]
        for i in range(0, len(items), MAX_BATCH):
            self.client.log_batch(self.run_id, metrics=items[i : i + MAX_BATCH])

    def set_tags(self, tags: Mapping[str, str]) -> None:
        self.client.log_batch(self.run_id, tags=[RunTag(k, str(v)) for k, v in tags.items()])

    def log_artifact(self, path: Path, artifact_path: str | None = None) -> None:
        self.client.log_artifact(self.run_id, str(path), artifact_path)

    def log_text(self, text: str, artifact_file: str) -> None:
        self.client.log_text(self.run_id, text, artifact_file)

    def log_figure(self, figure: Any, artifact_file: str) -> None:
        self.client.log_figure(self.run_id, figure, artifact_file)

    def log_datasets(self, datasets: Mapping[str, Dataset]) -> None:
        """Log datasets as the run's inputs, each under its context (``training``, ...).

        The store keeps one row per dataset of an experiment, inserted by the first run that
        names it, and checks for it before inserting without a lock: two parallel jobs that
        start together both insert it, and the second fails on the unique key (seen at a
        scaling sweep's first two jobs). The loser finds the row inserted when it tries again.
        """
        inputs = [
            DatasetInput(dataset, [InputTag(DATA_CONTEXT_TAG, context)])
            for context, dataset in datasets.items()
        ]
        for attempt in range(1, DATASET_ATTEMPTS + 1):
            try:
                self.client.log_inputs(self.run_id, datasets=inputs)
                return
            except (MlflowException, IntegrityError) as exc:
                if "unique constraint" not in str(exc).lower() or attempt == DATASET_ATTEMPTS:
                    raise

    def end(self, status: str) -> None:
        # MLflow would print two addresses per run on a server, of the UI's GenAI page: the
        # commands print the runs view's once (browse_line)
        os.environ.setdefault("MLFLOW_SUPPRESS_PRINTING_URL_TO_STDOUT", "true")
        self.client.set_terminated(self.run_id, status)


def start_run(
    uri: str,
    experiment: str,
    run_name: str,
    tags: Mapping[str, str],
    resume: str | None = None,
) -> JobRun:
    """A new run of ``experiment``, or the run ``resume`` (one that did not finish) running
    again with ``tags`` set; the caller ends it (:meth:`JobRun.end`).

    A resumed run keeps what its earlier attempts logged; its ``attempt`` tag counts them and
    the last one's ``error`` moves to ``error_attempt_<n>``.
    """
    experiment_id = ensure_experiment(uri, experiment)
    client = MlflowClient(tracking_uri=uri)
    try:
        if resume is None:
            run = client.create_run(experiment_id, run_name=run_name, tags=dict(tags))
            return JobRun(client, run.info.run_id, uri)
        earlier = client.get_run(resume)
        attempt = int(earlier.data.tags.get(ATTEMPT_TAG, "1")) + 1
        again = {**tags, ATTEMPT_TAG: str(attempt)}
        if "error" in earlier.data.tags:
            again[f"error_attempt_{attempt - 1}"] = earlier.data.tags["error"]
            client.delete_tag(resume, "error")
        client.update_run(resume, status="RUNNING")
        client.log_batch(resume, tags=[RunTag(k, str(v)) for k, v in again.items()])
    except MlflowException as exc:
        raise TrackingError(f"tracking store {uri} cannot be used: {first_line(exc)}") from None
    return JobRun(client, resume, uri, earlier.data.params)


@contextmanager
def job_run(
    uri: str,
    experiment: str,
    run_name: str,
    tags: Mapping[str, str],
    resume: str | None = None,
) -> Iterator[JobRun]:
    """A run that ends FINISHED, or FAILED with an ``error`` tag when the body raises;
    ``resume``: the run to run again (:func:`start_run`)."""
    job = start_run(uri, experiment, run_name, tags, resume)
    try:
        yield job
    except BaseException as exc:
        detail = "".join(traceback.format_exception_only(type(exc), exc)).strip()
        job.client.set_tag(job.run_id, "error", detail[:5000])
        job.end("FAILED")
        raise
    job.end("FINISHED")


class CurveLogger(MLFlowLogger):
    """Lightning's MLflow logger writing into an existing job run, which it never ends.

    The job owns its run's status (FINISHED or FAILED); Lightning's logger would otherwise mark
    the run FINISHED as soon as the first generator finished training.
    """

    def __init__(self, run: JobRun, prefix: str) -> None:
        super().__init__(tracking_uri=run.uri, run_id=run.run_id, prefix=prefix)

    def finalize(self, status: str = "success") -> None:
        """Nothing to end: see the class doc."""
