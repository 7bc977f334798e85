"""The two-branch networks, the channel rotations they learn under, and their training.

``model``: the ChatEMG network and its presets; ``channels``: the rotations and flips of the
electrode ring (training augments with them, decoding and scoring rotate by them);
``training``: Lightning training on single-intent chunks. Knows nothing of how a trained
network is decoded (:mod:`chatemg.generators.decoding`).
"""

from chatemg.generators.networks import channels, model, training

__all__ = ["channels", "model", "training"]
