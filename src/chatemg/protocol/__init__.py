"""The evaluation protocol: scenarios as metadata filters, support/query splits, windows."""

__all__ = ["dataset_scenarios", "scenarios", "splits", "windows"]
