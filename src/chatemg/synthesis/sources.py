"""Which real support windows a generator is handed: the sources of synthetic windows.

Prompts are the first ``prompt_length`` steps of real support windows whose prompt part holds
one intent only (so the prompt and the generator agree on what is being continued). Classic
augmentations transform the rest of the same real window, so their sources are the support
windows *labelled* with the intent the way the classifier's real support windows are (by their
last sample): a window whose real continuation runs into the next intent keeps the label that
continuation earned, never the prompt's.
"""

from __future__ import annotations

import numpy as np

from chatemg.errors import WindowError
from chatemg.generators import IntentGenerator
from chatemg.intents import INTENTS, Intent
from chatemg.protocol.splits import support_regions
from chatemg.protocol.windows import Windows, WindowSpec, extract_windows
from chatemg.recording import Recording


def single_intent_windows(
    recording: Recording, intent: Intent, length: int, support_seconds: float | None = None
) -> np.ndarray:
    """Windows of ``recording``'s support set that hold only ``intent``."""
    windows = _support_windows(recording, length, support_seconds, single_intent=True)
    return windows.x[windows.y == intent]


def prompt_sources(
    recording: Recording,
    intent: Intent,
    length: int,
    prompt_length: int,
    support_seconds: float | None = None,
) -> np.ndarray:
    """Support windows whose first ``prompt_length`` steps all carry ``intent``.

    Only the prompt must be of the intent: a window that ends just after a change of intent
    still holds a prompt of the intent before the change.
    """
    windows = _support_windows(recording, length, support_seconds)
    starts = windows.ends - (length - 1)
    prompt_labels = recording.labels[starts[:, None] + np.arange(prompt_length)]
    return windows.x[(prompt_labels == intent).all(axis=1)]


def augmentation_sources(
    recording: Recording, intent: Intent, length: int, support_seconds: float | None = None
) -> np.ndarray:
    """Support windows labelled ``intent`` by their last sample, as the Self baseline sees them.

    An augmentation keeps and perturbs a real window's continuation, so the window's label must
    describe that continuation. Sourcing augmentations from :func:`prompt_sources` instead gave
    relax windows whose continuations were open or close labelled relax - label noise that made
    jitter look far worse than it is.
    """
    windows = _support_windows(recording, length, support_seconds)
    return windows.x[windows.y == intent]


def _support_windows(
    recording: Recording,
    length: int,
    support_seconds: float | None,
    single_intent: bool = False,
) -> Windows:
    """Every support window at stride 1, labelled by its last sample: what sources are cut from."""
    regions = support_regions(recording, support_seconds)
    return extract_windows(recording, regions, WindowSpec(length, 1, single_intent=single_intent))


def generator_sources(
    recording: Recording,
    intent: Intent,
    generator: IntentGenerator,
    length: int,
    prompt_length: int,
    support_seconds: float | None,
) -> np.ndarray:
    """The real windows ``generator`` completes for ``intent``; an error if there are none."""
    if generator.reads_continuation:
        sources = augmentation_sources(recording, intent, length, support_seconds)
        missing = f"{length}-sample window labelled {intent.label}"
    else:
        sources = prompt_sources(recording, intent, length, prompt_length, support_seconds)
        missing = f"{prompt_length}-step run of {intent.label} inside a {length}-sample window"
    if len(sources) == 0:
        raise WindowError(
            f"recording {recording.id!r}: its support set has no {missing}, so there is nothing"
            " to prompt the generator with (shorten prompt_length or window.length)"
        )
    return sources


def single_intent_support(
    recording: Recording, length: int, support_seconds: float | None = None
) -> Windows:
    """Every support window that holds one intent only, labelled with it (what prompts are)."""
    parts = []
    for intent in INTENTS:
        x = single_intent_windows(recording, intent, length, support_seconds)
        parts.append(Windows(x, np.full(len(x), int(intent), np.int8), np.full(len(x), -1)))
    return Windows.concatenate(parts, length)
