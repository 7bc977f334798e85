"""How the session commands name one recording: a CSV file, or any reader's recording id."""

from __future__ import annotations

import argparse
from typing import Any

from chatemg.data.datasets import DATASETS, read_dataset
from chatemg.errors import ChatEMGError
from chatemg.recording import Recording


def add_recording_arguments(parser: argparse.ArgumentParser, optional: bool = False) -> None:
    parser.add_argument(
        "recording", nargs="?" if optional else None,
        help="an authors'-format CSV file, or with --dataset a recording id",
    )  # fmt: skip
    parser.add_argument(
        "--dataset", choices=sorted(DATASETS), default=None,
        help="read RECORDING as a recording id of this dataset (with --root)",
    )  # fmt: skip
    parser.add_argument("--root", default=None, help="the dataset's folder (with --dataset)")


def read_recording(args: argparse.Namespace, **options: Any) -> Recording:
    """The one recording the arguments name, read with reader ``options``."""
    if args.dataset is None:
        recordings = read_dataset("chatemg_csv", args.recording, **options)
        if len(recordings) != 1:
            raise ChatEMGError(
                f"{args.recording}: holds {len(recordings)} recordings; name one CSV file, or"
                " use --dataset chatemg_csv --root FOLDER with a recording id"
            )
        return recordings[0]
    recordings = read_dataset(args.dataset, args.root, **options)
    if args.recording not in recordings.ids:
        raise ChatEMGError(
            f"{args.dataset} under {args.root} has no recording {args.recording!r}"
            f" (e.g. {', '.join(recordings.ids[:3])})"
        )
    return recordings[args.recording]
