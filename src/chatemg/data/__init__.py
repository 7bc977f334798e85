"""Readers of every supported recording layout and the preprocessing they share.

Outside this package, import the modules named in ``__all__``: the dataset table
(``datasets``: read any dataset by name), the causal preprocessing a stream goes through
(``causal``), the simulator, motion labelling and lineage.
"""

__all__ = ["causal", "datasets", "lineage", "motions", "simulated"]
