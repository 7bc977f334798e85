"""The benchmark app: one Hydra job per cell (scenario, method, generator, classifier)."""

# the app; and the cell's protocol (which recordings a cell scores, on which windows), a job's
# config shaped as its cell runs it and a run's stored windows, which benchmarks measure
# outside a tracked job
__all__ = ["app", "cell", "job", "methods", "sources", "spec", "stored"]
