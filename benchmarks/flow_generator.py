"""Time the flow-matching generator: its training at the config's budget and its sampling speed.

Issue 49 asks of the second generator family that it train within about 15 minutes on 2 cores
and sample at least 100 windows/s. For each intent of ``--intents``, a
``conf/generator/flow.yaml`` generator (its own budget, or ``--experiment``'s
``budget.generator_train`` as that experiment's jobs get it; ``--set`` overrides either) is
trained on the intent's single-intent chunks of the ``--train`` recordings, as a benchmark fold
trains it (one model per intent, the project's Lightning recipe); wall and CPU seconds, steps
and the validation curve are reported per intent and summed over the intents (a fold trains
all three). Then each model completes ``--prompts`` real prompts (the first ``prompt_length``
steps of windows cut from its chunks) ``--completions`` times each, as the synthetic method
asks (``completions_per_prompt``), ``--repeats`` times: ``windows_per_s`` is the best repeat's
windows over its wall time, ``windows_per_cpu_s`` over the CPU time of the process (the first
call, which warms the allocator, is not timed). ``train_cpu_seconds`` likewise: on a loaded
machine, wall time measures the load as much as the generator.

The machine is reported with the numbers (CPU model, cores usable, torch threads, load average
before and after): on a shared machine another job's load slows both, so compare runs with
similar loads.

    .venv/bin/python benchmarks/flow_generator.py --dataset myoarmband \
        --root $CHATEMG_DATA_DIR/myoarmband --train condition=training0
    .venv/bin/python benchmarks/flow_generator.py --set train.max_steps=20  # a check, seconds

Prints one JSON object last. Measurements: benchmarks/flow_generator.md.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from hydra.utils import instantiate
from omegaconf import OmegaConf

from chatemg.bench.app import generator_config
from chatemg.config import compose_job, group_option
from chatemg.data.datasets import read_dataset
from chatemg.intents import INTENTS
from chatemg.protocol.windows import chunk_windows, intent_chunks
from chatemg.provenance import git_sha


def machine() -> dict[str, Any]:
    """What ran it: CPU model, logical cores (all and usable), torch's threads, the platform."""
    model = platform.processor() or "unknown"
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.is_file():
        names = [
            line.split(":", 1)[1].strip()
            for line in cpuinfo.read_text().splitlines()
            if line.startswith("model name")
        ]
        model = names[0] if names else model
    usable = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return {
        "cpu_model": model,
        "cpu_count": os.cpu_count(),
        "cpus_usable": usable,
        "torch_threads": torch.get_num_threads(),
        "torch": torch.__version__,
        "platform": platform.platform(),
    }


def load_average() -> list[float]:
    return [round(x, 2) for x in os.getloadavg()]


def flow_config(experiment: str | None, overrides: list[str]) -> Any:
    """The generator's config: the yaml's own budget, or ``experiment``'s as its jobs get it;
    then ``overrides`` (``a.b=value``) and no progress bar."""
    if experiment:
        config = generator_config(compose_job([f"experiment={experiment}", "generator=flow"]))
    else:
        config = group_option("generator", "flow")
    OmegaConf.set_struct(config, False)
    config = OmegaConf.merge(config, OmegaConf.from_dotlist(["train.progress_bar=false"]))
    return OmegaConf.merge(config, OmegaConf.from_dotlist(overrides))


def time_sampling(
    generator: Any, windows: np.ndarray, prompt: int, completions: int, repeats: int
) -> dict[str, Any]:
    """Windows per second of ``completions`` completions of each of ``windows``' prompts, in
    wall time and per CPU second of this process (all its threads: on a machine that other
    jobs load, what the sampler would reach on one quiet core)."""
    generator.complete_grouped(windows[:1], prompt, seed=0, n_per_window=2)  # warm-up
    seconds, cpu_seconds = [], []
    for repeat in range(repeats):
        start, cpu = time.perf_counter(), time.process_time()
        out = generator.complete_grouped(windows, prompt, seed=repeat, n_per_window=completions)
        seconds.append(time.perf_counter() - start)
        cpu_seconds.append(time.process_time() - cpu)
    return {
        "windows": len(out),
        "seconds": [round(s, 3) for s in seconds],
        "cpu_seconds": [round(s, 3) for s in cpu_seconds],
        "windows_per_s": round(len(out) / min(seconds), 1),
        "windows_per_cpu_s": round(len(out) / max(1e-9, min(cpu_seconds)), 1),
    }


def main(argv: list[str] | None = None) -> dict[str, object]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dataset", default="simulated")
    parser.add_argument("--root", default=None)
    parser.add_argument("--train", nargs="*", default=["condition=A"], help="key=value[,value]")
    parser.add_argument(
        "--experiment", default=None, help="whose budget.generator_train (default: the yaml's)"
    )
    parser.add_argument("--set", nargs="*", default=[], help="config overrides, a.b=value")
    parser.add_argument("--intents", default="relax,open,close")
    parser.add_argument("--prompts", type=int, default=64, help="prompts per intent")
    parser.add_argument("--completions", type=int, default=16, help="completions per prompt")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--threads", type=int, default=None)
    args = parser.parse_args(argv)
    if args.threads:
        torch.set_num_threads(args.threads)

    config = flow_config(args.experiment, args.set)
    resolved = OmegaConf.to_container(config, resolve=True)
    length, prompt = resolved["model"]["block_size"], resolved["model"]["prompt_length"]
    recordings = read_dataset(args.dataset, args.root).select_pairs(args.train)
    load_before = load_average()
    started = datetime.datetime.now(datetime.UTC)
    intents: dict[str, object] = {}
    for intent in [i for i in INTENTS if i.label in args.intents.split(",")]:
        chunks = [c for r in recordings for c in intent_chunks(r, intent, length + 1)]
        if not chunks:
            raise SystemExit(f"no {intent.label} chunk of {length + 1} samples to train on")
        generator = instantiate(config)
        wall, cpu = time.perf_counter(), time.process_time()
        generator.fit(chunks, seed=args.seed)
        wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
        result = generator.training_result()
        windows = chunk_windows(chunks, length, stride=max(1, length // 4))
        pick = np.random.default_rng(args.seed).permutation(len(windows))[: args.prompts]
        intents[intent.label] = {
            "chunks": len(chunks),
            "chunk_samples": int(sum(len(c) for c in chunks)),
            "train_seconds": round(wall, 1),
            "train_cpu_seconds": round(cpu, 1),
            "steps": result.steps,
            "seconds_per_step": round(wall / max(1, result.steps), 3),
            "val_losses": [round(v, 4) for v in result.val_losses],
            "best_val_loss": result.best_val_loss,
            "sampling": time_sampling(
                generator, windows[np.sort(pick)], prompt, args.completions, args.repeats
            ),
        }
        print(intent.label, json.dumps(intents[intent.label]), flush=True)
    trained = [v["train_seconds"] for v in intents.values()]
    speeds = [v["sampling"]["windows_per_s"] for v in intents.values()]
    summary = {
        "benchmark": "flow_generator",
        "git_sha": git_sha(),
        "date": started.isoformat(timespec="seconds"),
        "machine": machine(),
        "load_average_before": load_before,
        "load_average_after": load_average(),
        "dataset": args.dataset,
        "simulated": recordings.simulated,
        "train": args.train,
        "experiment": args.experiment,
        "overrides": args.set,
        "generator": {k: v for k, v in resolved.items() if k != "_convert_"},
        "parameters": sum(p.numel() for p in generator.network.parameters()),
        "prompt_length": prompt,
        "window_length": length,
        "completions_per_prompt": args.completions,
        "intents": intents,
        "train_seconds_all_intents": round(sum(trained), 1),
        "train_within_15_minutes": sum(trained) <= 15 * 60,
        "windows_per_s_min": min(speeds),
        "samples_100_windows_per_s": min(speeds) >= 100,
    }
    print(json.dumps(summary))
    return summary


if __name__ == "__main__":
    main()
