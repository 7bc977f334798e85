"""``chatemg-export``: a bundle as an embedded controller loads it (JSON + C header, or ONNX).

``--format json`` writes an LDA bundle's coefficients, intercepts, window scaling and
flattening (or, for ``lda_features``, its window features) and the bundle's preprocessing
recipe, and a C header with the same numbers beside it (``--format c``: the header alone);
``--format onnx`` writes any bundle (both LDAs, random forest, transformer) as an ONNX graph
that takes raw envelope windows. Before writing, each form is checked to predict as the bundle
does on a batch of check windows (the C header compiled and run where a C compiler is found);
a difference is a one-line error naming the bundle, and nothing is written. The bundle is a folder
``chatemg-adapt`` wrote or its registered model (``models:/NAME/VERSION``); it is checked as
``chatemg-infer`` checks it (the classifier files' SHA-256, skops' trusted types). What a
controller must do with each format: docs/sessions.md.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from chatemg.cli.common import add_tracking_argument, command_parser, run_command
from chatemg.session.bundle import Bundle
from chatemg.session.export import FORMATS, SUFFIX, export
from chatemg.session.logged import bundle_folder, is_model_uri
from chatemg.tracking import check_reachable


def parser() -> argparse.ArgumentParser:
    p = command_parser("chatemg-export", __doc__)
    p.add_argument("bundle", help="a folder written by chatemg-adapt, or models:/NAME/VERSION")
    p.add_argument("--format", required=True, choices=FORMATS, help="what to write")
    p.add_argument(
        "--out",
        type=Path,
        help="the file to write (default: controller.<suffix> in the bundle folder)",
    )
    add_tracking_argument(p)  # where a models:/ bundle is registered
    return p


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)

    def body() -> None:
        if is_model_uri(args.bundle):
            check_reachable(args.tracking_uri)
        with bundle_folder(args.tracking_uri, args.bundle) as folder:
            bundle = Bundle.load(folder)
            default = Path(folder) / f"controller{SUFFIX[args.format]}"
        if args.out is None and is_model_uri(args.bundle):
            default = Path(f"controller{SUFFIX[args.format]}")
        exported = export(bundle, args.format, args.out or default, name=args.bundle)
        print(f"{args.bundle}: {exported.line()}")

    return run_command("chatemg-export", body)


if __name__ == "__main__":
    sys.exit(main())
