"""Each dataset's default scenario mapping: which recordings train, which are new.

The mapping follows ``docs/data.md`` for the public stand-ins (Myo Armband: ``training0`` ->
``Test0``/``Test1``; CIIL: ``training`` -> ``trial_1..4``). The simulator and the authors' CSVs
are mapped by metadata convention: condition ``A`` trains and ``B`` is new; session ``1``
trains and ``2`` is new; subjects are left out one at a time. A CSV folder whose manifest names
conditions or sessions otherwise overrides the filters in its config.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import replace
from typing import Any

from chatemg.data.datasets import dataset_info
from chatemg.errors import ScenarioError
from chatemg.protocol.scenarios import ScenarioSpec

_BY_CONVENTION = {
    "condition": ScenarioSpec("condition", train={"condition": "A"}, infer={"condition": "B"}),
    "session": ScenarioSpec("session", train={"session": "1"}, infer={"session": "2"}),
    "subject": ScenarioSpec("subject", leave_one_subject_out=True),
}

SCENARIOS: dict[str, Mapping[str, ScenarioSpec]] = {
    "simulated": _BY_CONVENTION,
    "chatemg_csv": _BY_CONVENTION,
    "myoarmband": {
        "condition": ScenarioSpec(
            "condition",
            train={"condition": "training0"},
            infer={"condition": ["Test0", "Test1"]},
        ),
        "subject": ScenarioSpec("subject", leave_one_subject_out=True),
    },
    "ciil": {
        "session": ScenarioSpec(
            "session",
            train={"condition": "training"},
            infer={"condition": ["trial_1", "trial_2", "trial_3", "trial_4"]},
        ),
        "subject": ScenarioSpec("subject", leave_one_subject_out=True),
    },
}


def scenario_for(dataset: str, scenario: str, **overrides: Any) -> ScenarioSpec:
    """The default mapping of ``scenario`` on ``dataset``, with fields replaced by ``overrides``."""
    scenarios = SCENARIOS[dataset_info(dataset).name]
    if scenario not in scenarios:
        raise ScenarioError(
            f"dataset {dataset!r} has no {scenario!r} scenario; it has {', '.join(scenarios)}"
        )
    return replace(scenarios[scenario], **overrides)
