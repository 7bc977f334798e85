"""Generators of synthetic EMG: the generators themselves, and their rooms by role.

The generators (this level): the interface every one has (:class:`IntentGenerator`), the
ChatEMG model and its presets (:class:`TwoBranchGenerator`, what it shares with the variational
one: training, the decoding settings, save and load), the intent-conditioned model
(:class:`ConditionedChatEMGGenerator`) and the models a fold trains (:class:`IntentModel`,
:func:`intent_models`), the trivial generators it is compared with (:class:`Persistence`,
:class:`RandomWalk`, :class:`Nearest`), the variational and augmentation ones and the
flow-matching family (``flow``: a window's continuation drawn at once by integrating a learned
velocity field from noise, the prompt kept; their configs name them), and the copula that draws
a step's channels jointly (``coupling``: :class:`CoupledDraw`, :func:`fit_coupling`). Their
rooms, each a sub-package with its own face (docs/architecture.md, rule 3): ``scoring`` (how
close samples are to real data, how they differ, whether a classifier tells them apart),
``networks`` (the two-branch networks, channel rotations and training) and ``decoding`` (the
key-value-cache decoder, its compiled step and its engines, sampling and its draws, the memory
plan and roofline the generation benchmark measures). Trained models are kept by
:mod:`chatemg.zoo`, not here.
"""

from chatemg.generators import decoding, networks, scoring
from chatemg.generators.chatemg import ChatEMGGenerator, TwoBranchGenerator
from chatemg.generators.conditioned import (
    ConditionedChatEMGGenerator,
    IntentModel,
    SharedIntentModel,
    intent_models,
)
from chatemg.generators.coupling import CoupledDraw, change_correlation, fit_coupling
from chatemg.generators.decoding.cost import cache_bytes_per_sample
from chatemg.generators.decoding.decoder import RotationDecoder
from chatemg.generators.decoding.draws import CategoricalDraw, Draw, sample_next
from chatemg.generators.decoding.sampling import sample
from chatemg.generators.interface import IntentGenerator, TrainedGenerator
from chatemg.generators.networks.channels import flip_channels, rotate_channels, rotation_order
from chatemg.generators.networks.model import PRESETS, ChatEMG, ChatEMGConfig, preset
from chatemg.generators.networks.recipe import IntentChunks, TrainResult
from chatemg.generators.scoring.scores import nrmse, persistence_forecast
from chatemg.generators.trivial import Nearest, Persistence, RandomWalk

__all__ = [
    "PRESETS",
    "CategoricalDraw",
    "ChatEMG",
    "ChatEMGConfig",
    "ChatEMGGenerator",
    "ConditionedChatEMGGenerator",
    "CoupledDraw",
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
    "TwoBranchGenerator",
    "cache_bytes_per_sample",
    "change_correlation",
    "decoding",
    "fit_coupling",
    "flip_channels",
    "intent_models",
    "networks",
    "nrmse",
    "persistence_forecast",
    "preset",
    "rotate_channels",
    "rotation_order",
    "sample",
    "sample_next",
    "scoring",
]
