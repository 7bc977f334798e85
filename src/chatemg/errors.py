"""Errors a user can act on.

Bad input must end in one line naming the file (or config key) and the problem, never a
traceback. Everything raised for that reason derives from :class:`ChatEMGError`; the command
line catches exactly this class and exits with status 2.
"""

from pathlib import Path


class ChatEMGError(Exception):
    """Base class of every error caused by the user's input rather than by a bug."""


class DataError(ChatEMGError):
    """A data file or folder cannot be read as the dataset it claims to be."""

    def __init__(self, path: str | Path, problem: str) -> None:
        self.path = Path(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")


class ScenarioError(ChatEMGError):
    """A scenario selects recordings that cannot form a valid adaptation experiment."""


class WindowError(ChatEMGError):
    """Windows cannot be cut as configured (e.g. a support set shorter than one window)."""


class ConfigError(ChatEMGError):
    """A configuration value that cannot work (named by its key)."""


class TrackingError(ChatEMGError):
    """The MLflow tracking store cannot be reached or written."""
