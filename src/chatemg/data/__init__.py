"""Readers of every supported recording layout and the preprocessing they share.

Outside this package, import the modules named in ``__all__``: the dataset table
(``datasets``: read any dataset by name), the simulator, motion labelling and lineage.
"""

__all__ = ["datasets", "lineage", "motions", "simulated"]
