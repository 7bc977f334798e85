"""``chatemg-report``: rebuild a sweep's tables and figures from MLflow, never by hand.

Reads the sweep's FINISHED runs (default: the latest sweep of the experiment) from the same
tracking store the benchmark wrote to and writes ``report.md``, ``report.json``,
``tables/<scenario>.tex`` and the summary figures (PNG) into ``--out`` (default
``reports/<sweep_id>``): a folder small enough to commit. ``--html`` and ``--run-figures``
log the one-file HTML report and the per-run panels to MLflow, as a report run. Bad input
(unknown experiment or sweep, no finished run, a run without its results) is one line and
exit status 2, and leaves an existing report untouched.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from chatemg.cli.common import add_tracking_argument, command_parser, run_command
from chatemg.report.build import write_report
from chatemg.report.sweep import load_sweep
from chatemg.stats import MARGIN
from chatemg.tracking import browse_line


def parser() -> argparse.ArgumentParser:
    p = command_parser("chatemg-report", __doc__)
    add_tracking_argument(p)
    p.add_argument("--experiment", default="chatemg", help="MLflow experiment (default chatemg)")
    p.add_argument("--sweep-id", default=None, help="sweep to report (default: the latest)")
    p.add_argument("--out", type=Path, default=None, help="folder (default reports/<sweep_id>)")
    p.add_argument(
        "--html", action="store_true", help="also log the one-file HTML report to MLflow"
    )
    p.add_argument(
        "--run-figures", action="store_true",
        help="also log the per-run t-SNE and sample panels to MLflow (one report run)",
    )  # fmt: skip
    p.add_argument(
        "--margin", type=float, default=100 * MARGIN, metavar="POINTS",
        help="the smallest accuracy difference that matters, in percentage points, which"
        f" equivalence is read at (default {100 * MARGIN:g})",
    )  # fmt: skip
    return p


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)

    def body() -> None:
        sweep = load_sweep(args.tracking_uri, args.experiment, args.sweep_id)
        out = args.out or Path("reports") / sweep.sweep_id
        path = write_report(
            sweep, out, html=args.html, run_figures=args.run_figures, margin=args.margin / 100
        )
        print(f"report: {path}")
        print(browse_line(args.tracking_uri, args.experiment))

    return run_command("chatemg-report", body)


if __name__ == "__main__":
    sys.exit(main())
