"""What a benchmark job is called: its cell, and the ablation point it varies.

A run's name is what a reader finds it by in the MLflow UI and what a sweep's log prints
(``[start] condition/synthetic[chatemg]/lda``); the tags (:mod:`chatemg.bench.tags`) are what
reports read.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from omegaconf import DictConfig

from chatemg.tracking import NO_GENERATOR


def cell_name(scenario: str, method: str, generator: str, classifier: str) -> str:
    """``<scenario>/<method>[<generator>]/<classifier>``; only a method that takes a generator
    names one (``generator`` is ``none`` otherwise)."""
    middle = f"{method}[{generator}]" if generator != NO_GENERATOR else method
    return f"{scenario}/{middle}/{classifier}"


def generator_name(cfg: DictConfig, choices: Mapping[str, Any]) -> str:
    """The job's generator option, or ``none`` for a method that takes no generator."""
    takes = bool(cfg.method.get("takes_generator", False))
    return str(choices.get("generator", NO_GENERATOR)) if takes else NO_GENERATOR


def job_name(cfg: DictConfig, choices: Mapping[str, Any]) -> str:
    """The job's MLflow run name: its cell, and the ablation point it varies if any."""
    generator = generator_name(cfg, choices)
    name = cell_name(cfg.scenario.name, cfg.method.name, generator, choices["classifier"])
    ablation = cfg.get("ablation")  # set by +ablation=<knob>_<value> (conf/ablation_points.yaml)
    return name if ablation is None else f"{name} ({ablation.knob}={ablation.value})"
