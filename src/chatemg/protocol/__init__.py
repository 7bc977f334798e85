"""The evaluation protocol: scenarios as metadata filters, support/query splits, windows, and
the validation split of a scenario's pool that recipes are chosen on."""

__all__ = ["dataset_scenarios", "scenarios", "splits", "validation", "windows"]
