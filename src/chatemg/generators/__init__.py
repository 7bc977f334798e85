"""The ChatEMG generator: model, channel rotations, sampling and sample quality."""

from chatemg.generators.channels import flip_channels, rotate_channels, rotation_order
from chatemg.generators.cost import cache_bytes_per_sample
from chatemg.generators.decoder import RotationDecoder
from chatemg.generators.model import PRESETS, ChatEMG, ChatEMGConfig, preset
from chatemg.generators.quality import nrmse, persistence_forecast
from chatemg.generators.sampling import sample_cached, sample_naive, sample_next

__all__ = [
    "PRESETS",
    "ChatEMG",
    "ChatEMGConfig",
    "RotationDecoder",
    "cache_bytes_per_sample",
    "flip_channels",
    "nrmse",
    "persistence_forecast",
    "preset",
    "rotate_channels",
    "rotation_order",
    "sample_cached",
    "sample_naive",
    "sample_next",
]
