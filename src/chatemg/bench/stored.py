"""A benchmark run's synthetic windows, read back from the store it made them in.

Benchmarks that study a run's windows without training or sampling again (TSTR's ceiling, the
LDA factorial) take the run's ``generators`` tag - each fold's reuse keys by intent - and its
store; the windows come back as the run's cell made them, for the same recording and seed.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import dataclass
from pathlib import Path

from chatemg.bench.spec import CellSpec, ScoredRecording
from chatemg.intents import Intent
from chatemg.protocol.windows import Windows
from chatemg.synthesis import synthesize
from chatemg.zoo import GeneratorStore, load_generators


@dataclass(frozen=True)
class StoredSynthesis:
    """Where a run's synthetic windows are: its store and each fold's generator keys."""

    store: GeneratorStore
    keys: dict[str, dict[str, str]]  # fold -> intent label -> reuse key

    def windows(self, item: ScoredRecording, spec: CellSpec) -> Windows:
        """The recording's synthetic windows, as the run's cell made them (same seed);
        refused with the store's path where a key is not stored."""
        keys = {Intent[label.upper()]: key for label, key in self.keys[item.fold.name].items()}
        folders = {intent: self.store.get(key) for intent, key in keys.items()}
        if any(folder is None for folder in folders.values()):
            raise SystemExit(f"{self.store.root}: not every key of fold {item.fold.name} stored")
        generators = load_generators(folders)
        return synthesize(
            item.recording, generators, spec.n_synthetic, spec.window.length,
            spec.prompt_length, item.seed, self.store, keys,
            support_seconds=spec.support_seconds,
        )  # fmt: skip


def add_store_arguments(parser: argparse.ArgumentParser) -> None:
    """``--store`` and ``--keys``: where a benchmark reads a run's synthetic windows."""
    parser.add_argument("--store", type=Path, help="the store a run made its windows in")
    parser.add_argument("--keys", help="that run's generators tag (JSON)")


def stored_from(
    parser: argparse.ArgumentParser, args: argparse.Namespace
) -> StoredSynthesis | None:
    """The run's stored windows the arguments name (None without them); refused, through the
    parser, where only one of the two is given."""
    if (args.store is None) != (args.keys is None):
        parser.error("--store and --keys go together")
    if args.keys is None:
        return None
    return StoredSynthesis(GeneratorStore(args.store), json.loads(args.keys))
