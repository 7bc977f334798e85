"""Generators of synthetic EMG: the ChatEMG networks, their training, sampling and scores.

The door for code outside this package: the interface every generator has
(:class:`IntentGenerator`), the ChatEMG model and its presets, the intent-conditioned model
(:class:`ConditionedChatEMGGenerator`) and the models a fold trains (:class:`IntentModel`,
:func:`intent_models`), the trivial generators it is
compared with (:class:`Persistence`, :class:`RandomWalk`, :class:`Nearest`), and the
modules named in ``__all__`` - ``scores`` (how close samples are to real data),
``fidelity`` (how they differ from it, measure by measure), ``discriminative`` (whether a
classifier tells them apart), ``sampling`` and ``cost`` (the decoder's memory plan and
roofline, which the generation benchmark measures) and ``static_decoder`` (the compiled
step's switch, which it times). Trained models are kept by
:mod:`chatemg.zoo`, not here.
"""

from chatemg.generators import cost, discriminative, fidelity, sampling, scores, static_decoder
from chatemg.generators.channels import flip_channels, rotate_channels, rotation_order
from chatemg.generators.chatemg import ChatEMGGenerator
from chatemg.generators.conditioned import (
    ConditionedChatEMGGenerator,
    IntentModel,
    SharedIntentModel,
    intent_models,
)
from chatemg.generators.cost import cache_bytes_per_sample
from chatemg.generators.decoder import RotationDecoder
from chatemg.generators.interface import IntentGenerator, TrainedGenerator
from chatemg.generators.model import PRESETS, ChatEMG, ChatEMGConfig, preset
from chatemg.generators.sampling import CategoricalDraw, Draw, sample, sample_next
from chatemg.generators.scores import nrmse, persistence_forecast
from chatemg.generators.training import IntentChunks, TrainResult
from chatemg.generators.trivial import Nearest, Persistence, RandomWalk

__all__ = [
    "PRESETS",
    "CategoricalDraw",
    "ChatEMG",
    "ChatEMGConfig",
    "ChatEMGGenerator",
    "ConditionedChatEMGGenerator",
    "Draw",
    "IntentChunks",
    "IntentGenerator",
    "IntentModel",
    "Nearest",
    "Persistence",
    "RandomWalk",
    "RotationDecoder",
    "SharedIntentModel",
    "TrainResult",
    "TrainedGenerator",
    "cache_bytes_per_sample",
    "cost",
    "discriminative",
    "fidelity",
    "flip_channels",
    "intent_models",
    "nrmse",
    "persistence_forecast",
    "preset",
    "rotate_channels",
    "rotation_order",
    "sample",
    "sample_next",
    "sampling",
    "scores",
    "static_decoder",
]
