"""The packaged Hydra configs (``chatemg/conf``), for the app and for commands outside it.

The configs ship inside the package, so a non-editable install has them; nothing reads a
YAML file by its path. ``chatemg-bench`` finds them as ``pkg://chatemg.conf``; commands that
need one option of a group (``chatemg-adapt``'s classifier, a transfer job's second data
source, the benchmarks' generators) compose it with Hydra here, so defaults lists and package
headers apply exactly as in a job.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

from hydra import compose, initialize_config_module
from hydra.core.global_hydra import GlobalHydra
from omegaconf import DictConfig, OmegaConf

import chatemg.conf  # noqa: F401  (adds the made groups, cell and ablation, before any listing)
from chatemg.errors import ConfigError

CONFIG_MODULE = "chatemg.conf"
CONFIG_PATH = f"pkg://{CONFIG_MODULE}"
PRIMARY_CONFIG = "bench"
#: The block of a method's, generator's or classifier's config that says how reports show it
#: (``label``, ``order``, ...): the bench tags each run with it, and it is never passed to the
#: class the rest of the config builds (:func:`buildable`).
DISPLAY = "display"


@contextmanager
def _hydra() -> Iterator[GlobalHydra]:
    """The running app's Hydra (inside a job), or one initialised on the packaged configs."""
    instance = GlobalHydra.instance()
    if instance.is_initialized():
        yield instance
        return
    with initialize_config_module(CONFIG_MODULE, version_base="1.3"):
        yield GlobalHydra.instance()


def group_options(group: str) -> list[str]:
    """The options of a config group (``data`` -> ``[chatemg_csv, ciil, ...]``), sorted."""
    with _hydra() as instance:
        return sorted(instance.config_loader().get_group_options(group))


def buildable(node: DictConfig) -> DictConfig:
    """``node`` without its :data:`DISPLAY` block: what ``instantiate`` builds its object from."""
    return OmegaConf.masked_copy(node, [k for k in node if k != DISPLAY])


def group_option(group: str, name: str) -> DictConfig:
    """``<group>/<name>`` as Hydra composes it, unresolved (its interpolations need a root),
    without its :data:`DISPLAY` block (:func:`buildable`): ready to instantiate.

    Raises :class:`ConfigError` naming the group's options when ``name`` is not one of them.
    """
    with _hydra() as instance:
        options = sorted(instance.config_loader().get_group_options(group))
        if name not in options:
            raise ConfigError(f"{group}={name!r} is not a config; use one of {', '.join(options)}")
        return buildable(compose(config_name=f"{group}/{name}")[group])  # Hydra's default package


def display_of(group: str, name: str) -> dict[str, str]:
    """The :data:`DISPLAY` block of ``<group>/<name>`` as Hydra composes it, each value as the
    bench tags it (:func:`display_text`: ``{"label": "Oracle (real)", "order": "60",
    "adds_windows": "true", ...}``); empty where the option has none or is no option of the
    group (a name from an older checkout)."""
    with _hydra() as instance:
        if name not in instance.config_loader().get_group_options(group):
            return {}
        node = compose(config_name=f"{group}/{name}")[group].get(DISPLAY)
        block = OmegaConf.to_container(node, resolve=True) if node else {}
        return {str(key): display_text(value) for key, value in block.items()}


def display_text(value: object) -> str:
    """A display value as a run's tag holds it: ``true`` / ``false`` for a flag, else its text."""
    return str(value).lower() if isinstance(value, bool) else str(value)


def compose_job(overrides: list[str], with_hydra: bool = False) -> DictConfig:
    """The benchmark's root config with ``overrides``, as ``chatemg-bench`` would compose it.

    ``with_hydra`` keeps the ``hydra`` node (runtime choices, the sweeper's parameters).
    """
    with _hydra():
        return compose(PRIMARY_CONFIG, overrides=overrides, return_hydra_config=with_hydra)
