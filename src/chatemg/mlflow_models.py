"""Folders as MLflow models: log one to a run, register it, download it by model URI.

chatemg's trained artifacts are folders that load with chatemg's own code (a generator's store
entry, a classifier bundle). As MLflow models they are ``pyfunc`` models with a
``loader_module``: the folder is the model's ``data/<name>``, and loading calls the module's
``_load_pyfunc(path)``. The model carries that code: the ``chatemg`` package's source is its
``code/chatemg`` (``code_paths``), which pyfunc puts first on ``sys.path`` when it loads, and
its ``requirements.txt`` pins the third-party packages that code imports. No index serves
chatemg, so a pin of chatemg itself could never be installed; carried as source, a model runs
with the code that trained it wherever its requirements are installed (``mlflow models
predict`` in a fresh environment), a newer chatemg beside it included. An input example (cut
from the embedded simulator by the caller: never a patient's data) shows a user the input's
shape. The logged model belongs to the run that made it (its experiment, its lineage) and gets
a registered version, so the UI's Models page lists it and any machine that reaches the server
can fetch it by ``models:/NAME/VERSION`` or ``models:/NAME@ALIAS``.
"""

from __future__ import annotations

import os
import re
import shutil
import tempfile
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from importlib.metadata import version
from pathlib import Path
from typing import Any

import mlflow
import numpy as np
from mlflow.entities.model_registry import ModelVersion
from mlflow.exceptions import MlflowException
from mlflow.models import Model, ModelSignature
from mlflow.tracking import MlflowClient

import chatemg
from chatemg.errors import ChatEMGError
from chatemg.tracking import first_line

MODEL_URI = re.compile(r"models:/(?P<name>[^/@]+)(?:/(?P<version>\d+)|@(?P<alias>[\w-]+))")


class ModelURIError(ChatEMGError):
    """A model URI that names nothing usable on the tracking server."""


#: The distributions the loader modules' code imports (``chatemg.zoo.registry``'s chain for a
#: generator, ``chatemg.session.logged``'s for a bundle); their own dependencies follow them.
#: A slow test (``tests/test_mlflow_models.py``) installs only these in a new venv and serves.
LOADING_PACKAGES = (
    "torch", "numpy", "mlflow", "hydra-core", "lightning", "scikit-learn", "scipy", "pandas",
    "filelock",
)  # fmt: skip


def requirements() -> list[str]:
    """The pins a serving environment needs, at the versions installed here (stated: inferring
    them would load the model). Public versions: ``torch==2.13.0``, not its ``+cpu`` build tag,
    so that a GPU machine's index can serve the same release."""
    return [f"{package}=={version(package).split('+')[0]}" for package in LOADING_PACKAGES]


@contextmanager
def tracking_uri(uri: str) -> Iterator[None]:
    """MLflow's fluent model calls read the process-wide tracking URI: set it for a block."""
    previous = mlflow.get_tracking_uri()
    mlflow.set_tracking_uri(uri)
    try:
        yield
    finally:
        mlflow.set_tracking_uri(previous)


def log_folder_model(
    uri: str,
    run_id: str,
    folder: Path,
    *,
    data_name: str,
    loader_module: str,
    signature: ModelSignature,
    input_example: np.ndarray | tuple[np.ndarray, dict[str, Any]],
    register_as: str,
    tags: Mapping[str, str],
    metadata: Mapping[str, Any] | None = None,
    description: str | None = None,
) -> ModelVersion:
    """Log ``folder`` as a pyfunc model of run ``run_id`` and register it as ``register_as``.

    The logged model is created in the run's own experiment (MLflow's fluent default would
    put it in the Default experiment) and the run is left open: its job ends it.
    """
    client = MlflowClient(tracking_uri=uri)
    experiment_id = client.get_run(run_id).info.experiment_id
    logged = client.create_logged_model(
        experiment_id, name=data_name, source_run_id=run_id, tags=dict(tags)
    )
    with tracking_uri(uri), tempfile.TemporaryDirectory() as tmp:
        data = Path(tmp) / data_name  # becomes the model's data/<data_name>
        shutil.copytree(folder, data)
        info = Model.log(
            artifact_path=None,
            flavor=mlflow.pyfunc,
            run_id=run_id,
            model_id=logged.model_id,
            loader_module=loader_module,
            data_path=str(data),
            code_paths=[str(Path(chatemg.__file__).parent)],  # the model's code/chatemg
            signature=signature,
            input_example=input_example,
            pip_requirements=requirements(),
            metadata=dict(metadata or {}),
        )
        registered = mlflow.register_model(info.model_uri, register_as, tags=dict(tags))
    if description:
        client.update_registered_model(register_as, description)
    return registered


def resolve_version(uri: str, model_uri: str) -> ModelVersion:
    """The registered version ``models:/NAME/VERSION`` or ``models:/NAME@ALIAS`` names."""
    match = MODEL_URI.fullmatch(model_uri)
    if match is None:
        raise ModelURIError(f"{model_uri}: expected models:/NAME/VERSION or models:/NAME@ALIAS")
    client = MlflowClient(tracking_uri=uri)
    try:
        if match["alias"]:
            return client.get_model_version_by_alias(match["name"], match["alias"])
        return client.get_model_version(match["name"], match["version"])
    except MlflowException as exc:
        raise ModelURIError(f"{model_uri}: not on {uri} ({first_line(exc)})") from None


def download_model_folder(uri: str, model_uri: str, data_name: str, destination: Path) -> Path:
    """The model's ``data/<data_name>`` folder, downloaded under ``destination``."""
    os.environ.setdefault("MLFLOW_ENABLE_ARTIFACTS_PROGRESS_BAR", "false")  # a CLI's one line
    with tracking_uri(uri):
        try:
            local = mlflow.artifacts.download_artifacts(
                artifact_uri=f"{model_uri.rstrip('/')}/data/{data_name}",
                dst_path=str(destination),
            )
        except (MlflowException, OSError) as exc:
            raise ModelURIError(
                f"{model_uri}: cannot be downloaded from {uri} ({first_line(exc)})"
            ) from None
    return Path(local)
