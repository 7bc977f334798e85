"""The three ways of training a classifier for a new recording (METHOD.md section 6).

- ``self``: the support set alone;
- ``finetune``: pre-train on the windows of the fold's generator-training recordings, then
  adapt on the support set (what *adapt* means per classifier is documented on it);
- ``synthetic``: the support set plus the generators' synthetic windows (the ChatEMG method).
"""

from __future__ import annotations

import copy
from enum import StrEnum

from chatemg.classifiers import IntentClassifier
from chatemg.protocol.windows import Windows


class Method(StrEnum):
    SELF = "self"
    FINETUNE = "finetune"
    SYNTHETIC = "synthetic"


def train_classifier(
    method: Method,
    classifier: IntentClassifier,
    support: Windows,
    *,
    pretrained: IntentClassifier | None = None,
    synthetic: Windows | None = None,
) -> IntentClassifier:
    """A classifier trained for one recording by ``method`` (fresh, or a copy of ``pretrained``)."""
    if method is Method.SELF:
        return classifier.fit(support.x, support.y)
    if method is Method.FINETUNE:
        if pretrained is None:
            raise ValueError("finetune needs the fold's pre-trained classifier")
        return copy.deepcopy(pretrained).adapt(support.x, support.y)
    if synthetic is None:
        raise ValueError("synthetic needs the recording's synthetic windows")
    both = Windows.concatenate([support, synthetic], support.x.shape[1])
    return classifier.fit(both.x, both.y)
