"""Generators of synthetic EMG: the ChatEMG networks, their training, sampling and scores.

The door for code outside this package: the interface every generator has
(:class:`IntentGenerator`), the ChatEMG model and its presets, and three modules named in
``__all__`` - ``scores`` (how close samples are to real data), ``sampling`` and ``cost`` (the
decoder's memory plan and roofline, which the generation benchmark measures). Trained models
are kept by :mod:`chatemg.zoo`, not here.
"""

from chatemg.generators import cost, sampling, scores
from chatemg.generators.channels import flip_channels, rotate_channels, rotation_order
from chatemg.generators.chatemg import ChatEMGGenerator
from chatemg.generators.cost import cache_bytes_per_sample
from chatemg.generators.decoder import RotationDecoder
from chatemg.generators.interface import IntentGenerator, TrainedGenerator
from chatemg.generators.model import PRESETS, ChatEMG, ChatEMGConfig, preset
from chatemg.generators.sampling import CategoricalDraw, Draw, sample, sample_next
from chatemg.generators.scores import nrmse, persistence_forecast
from chatemg.generators.training import TrainResult

__all__ = [
    "PRESETS",
    "CategoricalDraw",
    "ChatEMG",
    "ChatEMGConfig",
    "ChatEMGGenerator",
    "Draw",
    "IntentGenerator",
    "RotationDecoder",
    "TrainResult",
    "TrainedGenerator",
    "cache_bytes_per_sample",
    "cost",
    "flip_channels",
    "nrmse",
    "persistence_forecast",
    "preset",
    "rotate_channels",
    "rotation_order",
    "sample",
    "sample_next",
    "sampling",
    "scores",
]
