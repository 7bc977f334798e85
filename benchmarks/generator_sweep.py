"""Sweep a generator's training settings: held-out teacher-forced loss against the floor.

Each ``--variant`` is a space-separated list of config overrides (``train.lr=3e-3
model.dropout=0``) applied on top of ``--generator`` and ``--set``; every variant trains one
intent's model on the ``--train`` recordings and is scored by its cross-entropy per value on
``--windows`` held-out windows of the ``--heldout`` recordings, beside the step-change floor
(:mod:`chatemg.generators.scoring.scores`) on the same windows. One JSON line per variant. This is
how the CPU recipe's learning rate, warmup, dropout and batch size were chosen
(``benchmarks/generator_sweep.md``)::

    nice -n 10 .venv/bin/python benchmarks/generator_sweep.py --dataset ciil \\
        --root $CHATEMG_DATA_DIR/ciil --train session=1 --heldout session=2 --intent close \\
        --set train.max_steps=100 --variant "train.lr=1e-3" "train.lr=3e-3"
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import torch
from hydra.utils import instantiate
from omegaconf import OmegaConf

from chatemg.config import group_option
from chatemg.data.datasets import read_dataset
from chatemg.generators.scoring.scores import step_change_floor
from chatemg.intents import INTENTS
from chatemg.protocol.windows import chunk_windows, intent_chunks
from chatemg.provenance import git_sha, machine


def main(argv: list[str] | None = None) -> list[dict[str, object]]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dataset", default="simulated")
    parser.add_argument("--root", default=None)
    parser.add_argument("--train", nargs="*", default=["condition=A"])
    parser.add_argument("--heldout", nargs="*", default=["condition=B"])
    parser.add_argument("--intent", default="close")
    parser.add_argument("--generator", default="chatemg")
    parser.add_argument("--set", nargs="*", default=[], help="overrides of every variant")
    parser.add_argument("--variant", nargs="+", default=[""], help="space-separated overrides")
    parser.add_argument("--windows", type=int, default=32, help="held-out windows scored")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)

    recordings = read_dataset(args.dataset, args.root)
    intent = next(i for i in INTENTS if i.label == args.intent)
    base = group_option("generator", args.generator)
    OmegaConf.set_struct(base, False)  # overrides may name fields the YAML leaves at defaults
    base = OmegaConf.merge(base, OmegaConf.from_dotlist(args.set))
    length = int(instantiate(base).model.block_size) + 1
    train = [c for r in recordings.select_pairs(args.train) for c in intent_chunks(r, intent)]
    held = [c for r in recordings.select_pairs(args.heldout) for c in intent_chunks(r, intent)]
    windows = chunk_windows(held, length, stride=length)
    windows = windows[np.sort(np.random.default_rng(args.seed).permutation(len(windows)))]
    windows = windows[: args.windows]
    floor = step_change_floor(train).nll(windows)
    rows = []
    for variant in args.variant:
        config = OmegaConf.merge(base, OmegaConf.from_dotlist(variant.split()))
        generator = instantiate(config)
        start = time.perf_counter()
        generator.fit(train, args.seed)
        row = {
            "variant": variant,
            "intent": intent.label,
            "train_seconds": round(time.perf_counter() - start, 1),
            "steps": generator.result.steps,
            "best_val_loss": generator.result.best_val_loss,
            "val_losses": [round(v, 3) for v in generator.result.val_losses],
            "nll": round(generator.nll(windows), 4),
            "nll_floor": round(floor, 4),
            "git_sha": git_sha(),
            "machine": machine(),
        }
        print(json.dumps(row), flush=True)
        rows.append(row)
    return rows


if __name__ == "__main__":
    main()
