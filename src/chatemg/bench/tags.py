"""The tags a benchmark job's run carries: what reports read to tell cells, sweeps and
variants apart, and how they show each row.

A run is tagged with its cell (dataset, scenario, method, generator, classifier), its sweep,
whether its data are simulated, the commit and command that made it, its own overrides (what
tells a sweep's variants apart), the study design and ablation point it belongs to, and the
display blocks of its method, generator and classifier (``method_label``, ``generator_order``,
...): the report shows a run's rows by these, read from the run itself.
"""

from __future__ import annotations

import json
import os
import shlex
import sys
from collections.abc import Mapping
from typing import Any

from omegaconf import DictConfig

from chatemg.bench.callbacks import PARENT_ENV
from chatemg.bench.naming import generator_name
from chatemg.bench.sources import dataset_names, dataset_tag
from chatemg.config import DISPLAY, display_text
from chatemg.provenance import git_sha
from chatemg.tracking import NO_GENERATOR, PARENT_TAG, source_tags


def display_tags(cfg: DictConfig, generator: str) -> dict[str, str]:
    """``<part>_<key>`` for each entry of the method's, generator's and classifier's display
    blocks (``method_label``, ``generator_order``, ...): what reports show a run's rows by,
    read from the run itself."""
    parts = {"method": cfg.method, "classifier": cfg.classifier}
    if generator != NO_GENERATOR:
        parts["generator"] = cfg.generator
    tags = {}
    for part, node in parts.items():
        for key, value in (node.get(DISPLAY) or {}).items():
            tags[f"{part}_{key}"] = display_text(value)
    return tags


def job_tags(cfg: DictConfig, choices: Mapping[str, Any], overrides: list[str]) -> dict[str, str]:
    """The tags a job's run carries: what reports read to tell cells, sweeps and variants apart.

    Raises :class:`ChatEMGError` when the data config names no dataset it can read.
    """
    generator = generator_name(cfg, choices)
    train_dataset, infer_dataset = dataset_names(cfg)
    tags = {
        "dataset": dataset_tag(train_dataset, infer_dataset),
        "train_dataset": train_dataset,
        "infer_dataset": infer_dataset,
        "scenario": cfg.scenario.name,
        "method": cfg.method.name,
        "generator": generator,
        "classifier": choices["classifier"],
        "sweep_id": cfg.sweep_id,
        "simulated": str("simulated" in (train_dataset, infer_dataset)).lower(),
        "git_sha": git_sha(),
        "command": shlex.join(["chatemg-bench", *sys.argv[1:]]),
        # this job's own overrides: what a report uses to tell a sweep's variants apart
        "overrides": json.dumps(list(overrides)),
    }
    design = cfg.report.get("design")
    if design:  # the study design whose families the report reads (chatemg.report.design)
        tags["design"] = str(design)
    ablation = cfg.get("ablation")
    if ablation is not None:  # which design choice this run varies, for the report's figure
        tags |= {"ablation_knob": str(ablation.knob), "ablation_value": str(ablation.value)}
    tags |= display_tags(cfg, generator)
    tags |= source_tags("chatemg-bench")
    if os.environ.get(PARENT_ENV):  # a sweep's job: a child of the sweep's run
        tags[PARENT_TAG] = os.environ[PARENT_ENV]
    return tags
