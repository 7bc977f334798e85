"""The two-branch networks, the channel rotations they learn under, and their training.

``model``: the ChatEMG network and its presets (``joint_head``: the joint-channel head it mixes
in); ``channels``: the rotations and flips of the electrode ring (training augments with them,
decoding and scoring rotate by them); ``recipe``: what a training run is given and gives back
(its config, the chunks, their split, its result); ``training``: the Lightning loop that runs
it, imported only where a generator trains (it is not imported here: Lightning costs seconds a
process that only samples would pay). Knows nothing of how a trained network is decoded
(:mod:`chatemg.generators.decoding`).
"""

from chatemg.generators.networks import channels, model, recipe

# training: a door this face lists but does not open (imported where a generator trains)
__all__ = ["channels", "model", "recipe", "training"]
