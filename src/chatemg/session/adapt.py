"""The one-session protocol's adaptation step: one motion in, a classifier bundle out.

The new recording's first open-relax-close motion (optionally only its first
``support_seconds`` of each intent) is the support set; each intent's generator completes
``n_synthetic`` prompts drawn from it; the classifier is trained on support + synthetic
windows. Every stage is timed, because the point is that this fits in a hospital session.

How many windows per intent a session makes unless told is chosen from data per classifier
(:func:`default_n_synthetic`): generating them is most of the patient's wait.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from importlib import resources
from typing import Any

import yaml

from chatemg.classifiers import IntentClassifier
from chatemg.data.causal import StreamRecipe
from chatemg.generators import IntentGenerator
from chatemg.intents import Intent
from chatemg.paper import N_SYNTHETIC, PROMPT_LENGTH
from chatemg.protocol.splits import support_windows
from chatemg.protocol.windows import Windows, WindowSpec, balanced
from chatemg.recording import Recording
from chatemg.session.bundle import Bundle
from chatemg.synthesis import synthesize


def session_windows_table() -> dict[str, Any]:
    """``conf/session_windows.yaml``: the counts per classifier read off a measured dose of
    windows (the report it names; :mod:`chatemg.report.window_count` is the rule)."""
    text = resources.files("chatemg.conf").joinpath("session_windows.yaml").read_text("utf-8")
    return yaml.safe_load(text)


def default_n_synthetic(classifier_name: str) -> int:
    """The windows per intent a session with ``classifier_name`` makes unless told: the
    count the decided study gives it (0 where ChatEMG's windows were not shown to help), or
    the paper's for a classifier the study did not measure."""
    table = session_windows_table()
    return int(table["per_classifier"].get(classifier_name, table["unmeasured"]))


def windows_reason(classifier_name: str) -> str:
    """One line of why :func:`default_n_synthetic` gives its count: the verdict, the
    shift with its interval, the subjects and the report."""
    table = session_windows_table()
    if classifier_name in table["why"]:
        return str(table["why"][classifier_name])
    return (
        f"{table['unmeasured']} windows per intent: the paper's count ({table['report']} did"
        f" not measure {classifier_name})"
    )


@dataclass(frozen=True)
class AdaptSettings:
    classifier_name: str
    n_synthetic: int = N_SYNTHETIC
    window: WindowSpec = WindowSpec()
    prompt_length: int = PROMPT_LENGTH
    support_seconds: float | None = None
    seed: int = 0


def adapt(
    recording: Recording,
    generators: Mapping[Intent, IntentGenerator],
    make_classifier: Callable[[], IntentClassifier],
    settings: AdaptSettings,
    generator_provenance: Mapping[str, Any] | None = None,
) -> Bundle:
    """Train a bundle for ``recording`` (see module doc); its summary holds the timings."""
    seconds: dict[str, float] = {}
    started = time.perf_counter()
    support = support_windows(recording, settings.window, settings.support_seconds)
    seconds["support"] = time.perf_counter() - started

    started = time.perf_counter()
    synthetic = synthesize(
        recording, generators, settings.n_synthetic, settings.window.length,
        settings.prompt_length, settings.seed, support_seconds=settings.support_seconds,
    )  # fmt: skip
    seconds["generate"] = time.perf_counter() - started

    started = time.perf_counter()
    # no synthetic window (the count where the evidence says they hurt): Self (balanced)
    training = (
        Windows.concatenate([support, synthetic], settings.window.length)
        if len(synthetic)
        else balanced(support, settings.seed)
    )
    classifier = make_classifier().fit(training.x, training.y)
    seconds["train"] = time.perf_counter() - started

    return Bundle(
        classifier=classifier,
        classifier_name=settings.classifier_name,
        window_length=settings.window.length,
        preprocessing=preprocessing_of(recording),
        generators=dict(generator_provenance or {}),
        summary={
            "recording": recording.id,
            "subject": recording.subject,
            "support_windows": len(support),
            "synthetic_windows": len(synthetic),
            # bundle.json's name for n_synthetic since its first bundles (a persisted format)
            "n_synthetic_per_intent": settings.n_synthetic,
            "support_seconds": settings.support_seconds,
            "prompt_length": settings.prompt_length,
            "seed": settings.seed,
            "seconds": seconds,
        },
    )


def preprocessing_of(recording: Recording) -> dict[str, Any]:
    """The recording's conversion (raw readers) and the causal stream recipe that matches it."""
    conversion = dict(recording.meta.get("conversion", {}))
    kernel = conversion.get("median_filter", {}).get("kernel", recording.meta.get("median_kernel"))
    recipe = StreamRecipe(median_kernel=int(kernel or 9), envelope=conversion.get("envelope"))
    return {**conversion, "stream": recipe.params()}
