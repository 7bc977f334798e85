"""How close a generator's windows are to real ones, whatever made them (no network here).

``scores``: proper scores (NLL and its floors, the energy score, NRMSE) and the simple
baselines any reader understands; ``fidelity``: how generated continuations differ from the real
ones, measure by measure; ``discriminative``: whether a classifier tells them apart. The floor
of the generators' rooms: a trivial generator is scored exactly as a network is.
"""

from chatemg.generators.scoring import discriminative, fidelity, scores

__all__ = ["discriminative", "fidelity", "scores"]
