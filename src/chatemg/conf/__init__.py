"""The packaged Hydra configs; importing the package adds the two groups that are made, not written.

Hydra imports this package when it reads ``pkg://chatemg.conf``, so the groups exist for every
composition (the app, ``chatemg.config``, the tests) before any override names them. Listing
their options first thing in a process (``group_options("cell")``) needs this package imported
beforehand: Hydra lists from a copy of its config store taken before it reads any file.

- ``cell``: a benchmark cell's method and, for a method that takes a generator, its generator,
  so one sweep pairs each generator with such a method only (``+cell=synthetic_jitter,self``):
  ``<method>`` for every ``method/`` option and ``<method>_<generator>`` for every ``generator/``
  option and every method whose file says ``takes_generator: true``. A new method or
  generator has its cell without an edit here.
- ``ablation``: experiment=ablation's points, one list (``ablation_points.yaml``): the option
  ``<knob>_<value>`` sets what that point changes over the experiment's baseline and tags the
  run with the knob and the value (``ablation.knob`` / ``ablation.value``).
"""

from __future__ import annotations

from importlib import resources
from typing import Any

import yaml
from hydra.core.config_store import ConfigStore
from omegaconf import OmegaConf

_HERE = resources.files(__name__)


def options(group: str) -> list[str]:
    """The option names of a group written as YAML files in this package."""
    files = _HERE.joinpath(group).iterdir()
    return sorted(f.name.removesuffix(".yaml") for f in files if f.name.endswith(".yaml"))


def _store(group: str, name: str, choices: dict[str, str], values: dict[str, Any]) -> None:
    """Option ``group/name``: the config choices it makes (``{"generator": "jitter"}``) and the
    dotted keys it sets, merged at the root as a ``# @package _global_`` file would be."""
    node = OmegaConf.create({"defaults": [{f"override /{g}": o} for g, o in choices.items()]})
    for key, value in values.items():
        OmegaConf.update(node, key, value)
    ConfigStore.instance().store(group=group, name=name, node=node, package="_global_")


def _yaml(group: str, name: str) -> dict[str, Any]:
    """The mapping ``<group>/<name>.yaml`` writes (read as a file: no composition yet)."""
    text = _HERE.joinpath(group, f"{name}.yaml").read_text(encoding="utf-8")
    return yaml.safe_load(text) or {}


def _cells() -> None:
    for method in options("method"):
        _store("cell", method, {"method": method}, {})
        if _yaml("method", method).get("takes_generator"):
            for generator in options("generator"):
                choices = {"method": method, "generator": generator}
                _store("cell", f"{method}_{generator}", choices, {})


def _ablation_points() -> None:
    """``ablation_points.yaml``: knob -> value -> settings, where a ``/group`` key chooses a
    config and any other key is the dotted path of a value."""
    points = yaml.safe_load(_HERE.joinpath("ablation_points.yaml").read_text(encoding="utf-8"))
    for knob, values in points.items():
        for value, settings in values.items():
            choices = {k.removeprefix("/"): v for k, v in settings.items() if k.startswith("/")}
            fields = {k: v for k, v in settings.items() if not k.startswith("/")}
            tags = {"ablation.knob": knob, "ablation.value": str(value)}
            _store("ablation", f"{knob}_{value}", choices, tags | fields)


_cells()
_ablation_points()
