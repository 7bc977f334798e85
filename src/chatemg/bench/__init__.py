"""The benchmark app: one Hydra job per cell (scenario, method, generator, classifier)."""

__all__ = ["app"]
