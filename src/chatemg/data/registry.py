"""The datasets chatemg reads, by name: reader, default scenario mapping and citation.

The scenario mapping follows ``shared/data/README.md`` for the public stand-ins. The simulator
and the authors' CSVs are mapped by metadata convention: condition ``A`` trains and ``B`` is
new; session ``1`` trains and ``2`` is new; subjects are left out one at a time. A CSV folder
whose manifest names conditions or sessions otherwise overrides the filters in its config.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from chatemg.data.chatemg_csv import read_chatemg_csv
from chatemg.data.ciil import read_ciil
from chatemg.data.myoarmband import read_myoarmband
from chatemg.data.simulated import read_simulated
from chatemg.errors import ChatEMGError, ScenarioError
from chatemg.protocol.scenarios import ScenarioSpec
from chatemg.recording import RecordingSet

Reader = Callable[..., RecordingSet]

_BY_CONVENTION = {
    "condition": ScenarioSpec("condition", train={"condition": "A"}, infer={"condition": "B"}),
    "session": ScenarioSpec("session", train={"session": "1"}, infer={"session": "2"}),
    "subject": ScenarioSpec("subject", leave_one_subject_out=True),
}


@dataclass(frozen=True)
class DatasetInfo:
    """What chatemg knows about one dataset."""

    name: str
    reader: Reader
    scenarios: Mapping[str, ScenarioSpec]
    citation: str
    needs_root: bool = True
    stitches: bool = False


DATASETS: dict[str, DatasetInfo] = {
    info.name: info
    for info in (
        DatasetInfo(
            "simulated",
            read_simulated,
            _BY_CONVENTION,
            "chatemg's built-in simulator (chatemg.data.simulated); not real EMG.",
            needs_root=False,
        ),
        DatasetInfo(
            "chatemg_csv",
            read_chatemg_csv,
            _BY_CONVENTION,
            "Xu et al., ChatEMG, IEEE Robotics and Automation Letters, 2024 (recording format).",
        ),
        DatasetInfo(
            "myoarmband",
            read_myoarmband,
            {
                "condition": ScenarioSpec(
                    "condition",
                    train={"condition": "training0"},
                    infer={"condition": ["Test0", "Test1"]},
                ),
                "subject": ScenarioSpec("subject", leave_one_subject_out=True),
            },
            "Côté-Allard et al., Deep learning for electromyographic hand gesture signal"
            " classification using transfer learning, IEEE TNSRE 27(4), 2019.",
            stitches=True,
        ),
        DatasetInfo(
            "ciil",
            read_ciil,
            {
                "session": ScenarioSpec(
                    "session",
                    train={"condition": "training"},
                    infer={"condition": ["trial_1", "trial_2", "trial_3", "trial_4"]},
                ),
                "subject": ScenarioSpec("subject", leave_one_subject_out=True),
            },
            "CIIL ElectrodeShift dataset, LibEMG (Eddy et al., LibEMG: an open source library"
            " to facilitate the exploration of myoelectric control, IEEE Access, 2023).",
            stitches=True,
        ),
    )
}


class UnknownDatasetError(ChatEMGError):
    """A dataset name that no reader is registered for."""


def dataset_info(name: str) -> DatasetInfo:
    try:
        return DATASETS[name]
    except KeyError:
        raise UnknownDatasetError(
            f"unknown dataset {name!r}; known: {', '.join(DATASETS)}"
        ) from None


def read_dataset(name: str, root: str | Path | None = None, **options: Any) -> RecordingSet:
    """Read dataset ``name`` from ``root`` with reader ``options`` (envelope, filtering, ...)."""
    info = dataset_info(name)
    if info.needs_root and root is None:
        raise ChatEMGError(f"dataset {name!r} needs a root folder")
    return info.reader(root, **options)


def scenario_for(dataset: str, scenario: str, **overrides: Any) -> ScenarioSpec:
    """The default mapping of ``scenario`` on ``dataset``, with fields replaced by ``overrides``."""
    info = dataset_info(dataset)
    if scenario not in info.scenarios:
        raise ScenarioError(
            f"dataset {dataset!r} has no {scenario!r} scenario; it has {', '.join(info.scenarios)}"
        )
    return replace(info.scenarios[scenario], **overrides)
