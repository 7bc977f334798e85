"""What every chatemg command does the same way: one-line errors and one-line warnings.

A user who points a command at bad data must read what is wrong and where in one line, with
exit status 2, and no traceback; warnings (repaired input) are one line each as well. Ctrl-C
is one line and exit status 130 (128 + SIGINT, what a shell reports for it), and every
command answers ``--version``.
"""

from __future__ import annotations

import argparse
import os
import sys
import warnings
from collections.abc import Callable

from chatemg.errors import ChatEMGError
from chatemg.provenance import package_version

EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130
DEFAULT_TRACKING_URI = "sqlite:///mlflow.db"


def command_parser(prog: str, doc: str) -> argparse.ArgumentParser:
    """A command's parser: its name, the first line of its module doc, and ``--version``."""
    parser = argparse.ArgumentParser(prog=prog, description=doc.splitlines()[0])
    parser.add_argument("--version", action="version", version=version_line(prog))
    return parser


def version_line(prog: str) -> str:
    """``chatemg-report 0.1.0``: what ``--version`` prints."""
    return f"{prog} {package_version()}"


def interrupted(prog: str) -> int:
    """Ctrl-C: one line on stderr instead of a traceback, and the exit status for it."""
    print(f"{prog}: interrupted", file=sys.stderr)
    return EXIT_INTERRUPTED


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
    except KeyboardInterrupt:
        return interrupted(prog)
