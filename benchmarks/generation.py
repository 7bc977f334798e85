"""Time the cached sampler against the naive reference on the same model, prompts and machine.

Both samplers complete the same random prompts with the same random draws; the cached one must
reproduce the naive one's logits (max abs difference reported) and samples. Weights are a
random initialisation: the cost of sampling does not depend on training. The machine's load
average before and after is reported: another process on a shared core slows multi-threaded
small ops by up to 10x, so compare runs with similar loads (or use ``--threads 1``).

    .venv/bin/python benchmarks/generation.py --json
    .venv/bin/python benchmarks/generation.py --model chatemg_paper --device cuda --json
"""

from __future__ import annotations

import argparse
import json
import os
import time
from collections.abc import Callable

import torch

from chatemg.generators import PRESETS, ChatEMG, preset, sample_cached, sample_naive
from chatemg.provenance import git_sha


def _timed(run: Callable[[], object], device: torch.device) -> tuple[float, object]:
    """Seconds for one call of ``run`` (synchronising a GPU), and what it returned."""
    if device.type == "cuda":
        torch.cuda.synchronize(device)
    start = time.perf_counter()
    result = run()
    if device.type == "cuda":
        torch.cuda.synchronize(device)
    return time.perf_counter() - start, result


def main(argv: list[str] | None = None) -> dict[str, object]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", choices=sorted(PRESETS), default="chatemg")
    parser.add_argument("--batch", type=int, default=8, help="prompts completed at once")
    parser.add_argument("--prompt", type=int, default=150, help="prompt length (steps)")
    parser.add_argument("--length", type=int, default=256, help="completed length (steps)")
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--threads", type=int, default=None, help="torch intra-op threads")
    parser.add_argument("--repeats", type=int, default=3, help="cached runs; the best is kept")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--weight-std",
        type=float,
        default=None,
        help="redraw every weight matrix from N(0, std): init logits are near-flat, so a "
        "logit difference means more on sharper weights (e.g. 0.1)",
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object last")
    args = parser.parse_args(argv)

    if args.threads is not None:
        torch.set_num_threads(args.threads)
    device = torch.device(args.device)
    torch.manual_seed(args.seed)
    config = preset(args.model, block_size=max(args.length, PRESETS[args.model].block_size))
    model = ChatEMG(config)
    if args.weight_std is not None:
        with torch.no_grad():
            for p in model.parameters():
                if p.dim() >= 2:
                    p.normal_(0.0, args.weight_std)
    model = model.to(device).eval()
    prompts = torch.randint(0, config.vocab_size, (args.batch, args.prompt, config.n_channels))

    def draws() -> torch.Generator:
        return torch.Generator().manual_seed(args.seed)

    def naive() -> object:
        return sample_naive(model, prompts, args.length, generator=draws(), return_logits=True)

    def cached(return_logits: bool = False) -> object:
        return sample_cached(
            model, prompts, args.length, generator=draws(), return_logits=return_logits
        )

    load_before = os.getloadavg()[0]
    _, (cached_tokens, cached_logits) = _timed(lambda: cached(return_logits=True), device)
    cached_s = min(_timed(cached, device)[0] for _ in range(args.repeats))
    naive_s, (naive_tokens, naive_logits) = _timed(naive, device)

    result: dict[str, object] = {
        "model": args.model,
        "params": model.num_params(),
        "batch": args.batch,
        "prompt": args.prompt,
        "length": args.length,
        "naive_s": round(naive_s, 3),
        "cached_s": round(cached_s, 4),
        "naive_samples_per_s": round(args.batch / naive_s, 3),
        "cached_samples_per_s": round(args.batch / cached_s, 2),
        "speedup": round(naive_s / cached_s, 1),
        "max_abs_logit_diff": float((naive_logits - cached_logits).abs().max()),
        "max_abs_logit": float(naive_logits.abs().max()),
        "samples_identical": bool(torch.equal(naive_tokens, cached_tokens)),
        "weight_std": args.weight_std,
        "naive_timed": "one full run",
        "cached_timed": f"best of {args.repeats} after one warm-up run",
        "load_average_1min": [round(load_before, 2), round(os.getloadavg()[0], 2)],
        "device": str(device),
        "torch": torch.__version__,
        "torch_threads": torch.get_num_threads(),
        "git_sha": git_sha(),
    }
    if args.json:
        print(json.dumps(result))
    else:
        for key, value in result.items():
            print(f"{key:>22}: {value}")
    return result


if __name__ == "__main__":
    main()
