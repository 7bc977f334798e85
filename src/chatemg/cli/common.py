"""What every chatemg command does the same way: one-line errors and one-line warnings.

A user who points a command at bad data must read what is wrong and where in one line, with
exit status 2, and no traceback; warnings (repaired input) are one line each as well.
"""

from __future__ import annotations

import argparse
import os
import sys
import warnings
from collections.abc import Callable

from chatemg.errors import ChatEMGError

EXIT_BAD_INPUT = 2
DEFAULT_TRACKING_URI = "sqlite:///mlflow.db"


def add_tracking_argument(parser: argparse.ArgumentParser) -> None:
    """``--tracking-uri``: $MLFLOW_TRACKING_URI, else the benchmark's default SQLite file."""
    parser.add_argument(
        "--tracking-uri",
        default=os.environ.get("MLFLOW_TRACKING_URI", DEFAULT_TRACKING_URI),
        help=f"MLflow tracking URI (default: $MLFLOW_TRACKING_URI, else {DEFAULT_TRACKING_URI})",
    )


def _one_line_warning(message, category, filename, lineno, file=None, line=None) -> None:
    print(f"warning: {message}", file=sys.stderr)


def run_command(prog: str, body: Callable[[], int | None]) -> int:
    """Run ``body``; a :class:`ChatEMGError` becomes ``prog: error: ...`` and exit status 2."""
    warnings.showwarning = _one_line_warning
    try:
        return body() or 0
    except ChatEMGError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
