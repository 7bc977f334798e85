"""The ChatEMG method's data: synthetic windows prompted from a recording's support set.

Three modules, one job each: ``sources`` picks the real support windows a generator is handed
(prompts, or whole windows for augmentations), ``making`` has each intent's generator complete
them (stored for reuse with a store) and ``quality`` scores a generator's continuations on the
query set's real windows. Code outside this package imports the names below.
"""

from chatemg.synthesis.making import check_n_synthetic, synthesize
from chatemg.synthesis.quality import (
    DiscriminativePool,
    DiscriminativeQuality,
    Quality,
    continuation_quality,
)
from chatemg.synthesis.sources import (
    augmentation_sources,
    prompt_sources,
    single_intent_support,
    single_intent_windows,
)

__all__ = [
    "DiscriminativePool",
    "DiscriminativeQuality",
    "Quality",
    "augmentation_sources",
    "check_n_synthetic",
    "continuation_quality",
    "prompt_sources",
    "single_intent_support",
    "single_intent_windows",
    "synthesize",
]
