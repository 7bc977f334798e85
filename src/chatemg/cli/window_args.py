"""``--window-length`` and ``--prompt-length`` of a command that runs trained generators.

A benchmark job completes prompts of ``prompt_length`` steps to windows of ``window.length``
steps, and logs both with its config (as the params ``window.length`` and ``prompt_length``);
its generators learnt contexts that long. A command that reuses them takes the lengths from the
run that trained them, so that nobody types them again (a smoke run's generators take 64-step
windows, the paper's 256); a flag still wins. Lengths the generators cannot complete are one
line (exit status 2) before any work, not a sampler's traceback.
"""

from __future__ import annotations

import argparse
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

from mlflow.exceptions import MlflowException
from mlflow.tracking import MlflowClient

from chatemg.errors import ConfigError, TrackingError
from chatemg.generators import IntentGenerator
from chatemg.intents import Intent
from chatemg.paper import PROMPT_LENGTH, WINDOW_LENGTH
from chatemg.tracking import first_line

#: The benchmark's params and the flags that override them; without a run, the paper's values.
PARAMS = {"window.length": "--window-length", "prompt_length": "--prompt-length"}
PAPER = {"window.length": WINDOW_LENGTH, "prompt_length": PROMPT_LENGTH}


def add_window_arguments(parser: argparse.ArgumentParser) -> None:
    """The two flags, stored under the params' names (``args`` then logs like the run)."""
    for param, flag in PARAMS.items():
        parser.add_argument(
            flag, type=int, default=None, dest=param,
            help=f"default: the generators' run's {param}, else {PAPER[param]}",
        )  # fmt: skip


@dataclass(frozen=True)
class Length:
    """A length and where it came from, as the error line names it."""

    value: int
    source: str

    def __str__(self) -> str:
        return f"{self.value} ({self.source})"


def window_lengths(
    args: argparse.Namespace, uri: str, runs: Iterable[str]
) -> tuple[Length, Length]:
    """The window and prompt lengths: the flags, else what ``runs`` logged, else the paper's.

    The runs are those that trained the generators; runs that logged different values leave
    the choice to the flag.
    """
    flags = {param: vars(args)[param] for param in PARAMS}
    missing = [param for param, value in flags.items() if value is None]
    logged = _logged(uri, runs, missing) if missing else {}
    chosen = {}
    for param, flag in PARAMS.items():
        if flags[param] is not None:
            chosen[param] = Length(flags[param], flag)
        elif param in logged:
            chosen[param] = logged[param]
        else:
            chosen[param] = Length(PAPER[param], "the default")
    return chosen["window.length"], chosen["prompt_length"]


def _logged(uri: str, runs: Iterable[str], params: list[str]) -> dict[str, Length]:
    """The values of ``params`` the runs logged (one each, or a ConfigError naming the flag)."""
    client = MlflowClient(tracking_uri=uri)
    found: dict[str, dict[int, str]] = {}
    for run_id in dict.fromkeys(runs):
        try:
            logged = client.get_run(run_id).data.params
        except MlflowException as exc:
            raise TrackingError(f"run {run_id} on {uri}: {first_line(exc)}") from None
        for param in params:
            if param in logged:
                found.setdefault(param, {}).setdefault(int(logged[param]), run_id)
    chosen = {}
    for param, values in found.items():
        if len(values) > 1:
            raise ConfigError(
                f"the generators' runs used different {param} ({', '.join(map(str, values))});"
                f" give {PARAMS[param]}"
            )
        ((value, run_id),) = values.items()
        chosen[param] = Length(value, f"run {run_id}'s {param}")
    return chosen


def check_lengths(
    window: Length, prompt: Length, generators: Mapping[Intent, IntentGenerator]
) -> None:
    """Refuse, in one line, lengths the generators cannot complete (a ConfigError)."""
    if not 0 < prompt.value < window.value:
        raise ConfigError(
            f"prompt length {prompt} must be at least 1 and shorter than the window length {window}"
        )
    for intent, generator in generators.items():
        context = generator.context_length()
        if context is not None and window.value > context:
            raise ConfigError(
                f"window length {window} is longer than the {intent.label} generator's context"
                f" of {context} steps; give {PARAMS['window.length']} {context} or less"
            )
