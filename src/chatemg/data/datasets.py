"""The datasets chatemg reads, by name: reader, citation, and whether it needs a folder.

Which recordings of a dataset train and which are new in each scenario is the protocol's
business (:mod:`chatemg.protocol.dataset_scenarios`), not the readers'.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from chatemg.data.causal import CausalMedianFilter, CausalMyoEnvelope
from chatemg.data.chatemg_csv import read_chatemg_csv
from chatemg.data.ciil import read_ciil
from chatemg.data.envelope import MedianFilter
from chatemg.data.myoarmband import read_myoarmband
from chatemg.data.simulated import read_simulated
from chatemg.errors import ChatEMGError
from chatemg.recording import RecordingSet

Reader = Callable[..., RecordingSet]


@dataclass(frozen=True)
class DatasetInfo:
    """What chatemg knows about one dataset."""

    name: str
    reader: Reader
    citation: str
    needs_root: bool = True
    stitches: bool = False
    raw_myo: bool = False  # converts raw Myo files (takes ``envelope=``, a MyoEnvelope)


DATASETS: dict[str, DatasetInfo] = {
    info.name: info
    for info in (
        DatasetInfo(
            "simulated",
            read_simulated,
            "chatemg's built-in simulator (chatemg.data.simulated); not real EMG.",
            needs_root=False,
        ),
        DatasetInfo(
            "chatemg_csv",
            read_chatemg_csv,
            "Xu et al., ChatEMG, IEEE Robotics and Automation Letters, 2024 (recording format).",
        ),
        DatasetInfo(
            "myoarmband",
            read_myoarmband,
            "Côté-Allard et al., Deep learning for electromyographic hand gesture signal"
            " classification using transfer learning, IEEE TNSRE 27(4), 2019.",
            stitches=True,
            raw_myo=True,
        ),
        DatasetInfo(
            "ciil",
            read_ciil,
            "CIIL ElectrodeShift dataset, LibEMG (Eddy et al., LibEMG: an open source library"
            " to facilitate the exploration of myoelectric control, IEEE Access, 2023).",
            stitches=True,
            raw_myo=True,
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


def causal_options(name: str, median: bool = True) -> dict[str, Any]:
    """Reader options for the causal preprocessing (:mod:`chatemg.data.causal`): the causal
    median filter (``median=False``: none, for a stream that applies it itself) and, for raw
    Myo readers, the running DC."""
    options: dict[str, Any] = {"filtering": CausalMedianFilter() if median else MedianFilter(1)}
    if dataset_info(name).raw_myo:
        options["envelope"] = CausalMyoEnvelope()
    return options


def read_dataset(
    name: str, root: str | Path | None = None, *, causal: bool = False, **options: Any
) -> RecordingSet:
    """Read dataset ``name`` from ``root`` with reader ``options`` (envelope, filtering, ...);
    ``causal=True``: with the causal preprocessing (:func:`causal_options`) instead of the
    offline one."""
    info = dataset_info(name)
    if causal:
        options = {**causal_options(name), **options}
    if info.needs_root and root is None:
        raise ChatEMGError(f"dataset {name!r} needs a root folder")
    return info.reader(root, **options)
