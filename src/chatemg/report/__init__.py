"""Reports rebuilt from MLflow: load a sweep's runs, write tables, figures and the document."""

__all__ = ["build", "sweep"]
