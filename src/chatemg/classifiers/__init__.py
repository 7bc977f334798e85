"""Intent classifiers of the benchmark (LDA on the raw window or on its features, random forest,
transformer) behind one interface.

Each takes windows ``(N, L, 8)`` of envelope integers ``0..999`` and intents ``0 relax, 1 open,
2 close``; ``fit`` is *Self*/*ChatEMG* training, ``pretrain`` + ``adapt`` is *Fine-tune*
(:mod:`chatemg.classifiers.base`).
"""

from chatemg.classifiers.base import (
    CLASSES,
    IntentClassifier,
    check_labels,
    check_windows,
    flatten_scaled,
    scale_to_unit,
)
from chatemg.classifiers.features import FeatureLDAClassifier, window_features
from chatemg.classifiers.forest import RandomForestIntentClassifier
from chatemg.classifiers.linear import LDAClassifier
from chatemg.classifiers.shrinkage import ShrinkageLDA
from chatemg.classifiers.transformer import FitResult, TransformerClassifier, validation_split

__all__ = [
    "CLASSES",
    "FeatureLDAClassifier",
    "FitResult",
    "IntentClassifier",
    "LDAClassifier",
    "RandomForestIntentClassifier",
    "ShrinkageLDA",
    "TransformerClassifier",
    "check_labels",
    "check_windows",
    "flatten_scaled",
    "scale_to_unit",
    "validation_split",
    "window_features",
]
