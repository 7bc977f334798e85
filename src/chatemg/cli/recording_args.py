"""How the session commands name one recording: a CSV file, or any reader's recording id."""

from __future__ import annotations

import argparse

from chatemg.data.datasets import DATASETS, read_dataset
from chatemg.errors import ChatEMGError
from chatemg.recording import Recording


def add_recording_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "recording", help="an authors'-format CSV file, or with --dataset a recording id"
    )
    parser.add_argument(
        "--dataset", choices=sorted(DATASETS), default=None,
        help="read RECORDING as a recording id of this dataset (with --root)",
    )  # fmt: skip
    parser.add_argument("--root", default=None, help="the dataset's folder (with --dataset)")


def read_recording(args: argparse.Namespace) -> Recording:
    """The one recording the arguments name."""
    if args.dataset is None:
        recordings = read_dataset("chatemg_csv", args.recording)
        if len(recordings) != 1:
            raise ChatEMGError(
                f"{args.recording}: holds {len(recordings)} recordings; name one CSV file, or"
                " use --dataset chatemg_csv --root FOLDER with a recording id"
            )
        return recordings[0]
    recordings = read_dataset(args.dataset, args.root)
    if args.recording not in recordings.ids:
        raise ChatEMGError(
            f"{args.dataset} under {args.root} has no recording {args.recording!r}"
            f" (e.g. {', '.join(recordings.ids[:3])})"
        )
    return recordings[args.recording]
