"""Time the compiled step's own-position attention in three cache layouts, side by side.

Issue 26's profile of the compiled decoding step (benchmarks/generation.md) puts about half
of its time in one inductor loop: each row's single query attending to its own generated
positions, at the ``chatemg`` preset's sizes 8192 heads (2 branches x 8 prompts x 8
rotations x 16 completions x 4 heads) of 16 numbers. The bytes it must read (every cached key
and value once) would take a third of that time at the machine's read bandwidth. This asks
whether the cache's layout is what keeps inductor's loops from that limit: the same
attention, compiled the same way, over the same keys and values stored three ways:

- ``rows``: (heads, positions, 16), what the decoder stores and
  ``static_decoder.attend_written`` reads: every score a dot product of 16 numbers, one
  horizontal vector sum per position;
- ``heads_inner``: (positions, 16, heads): the vector lanes run over heads, no horizontal
  sum, but each reduction over positions strides by the whole cache row (8192 floats);
- ``blocked``: (heads / 8, positions, 16, 8): lanes over 8 heads, and each block of 8 heads
  contiguous, so every reduction walks memory in order.

Each layout gets its query in its own layout, made outside the timed call: inside the
decoding step the query comes out of the fused projection in the ``rows`` layout, and inductor
reads it there with a gather for the other two (measured in the step: slower than ``rows``
for ``heads_inner``), so a layout that wins here still needs the projection to write its
layout. Outputs are compared with ``rows``'s; ``GBps`` is the keys' and values' bytes over
the time, beside the machine's read bandwidth (``generation.read_bandwidth``, the generation
benchmark's: summing a 256 MiB buffer).

    .venv/bin/python benchmarks/own_attention.py --json
    .venv/bin/python benchmarks/own_attention.py --positions 32 --json
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable
from pathlib import Path

import torch

from chatemg.generators.decoding.static_decoder import attend_written
from chatemg.provenance import git_sha, machine, machine_line

sys.path.insert(0, str(Path(__file__).parent))  # the sibling script, run or loaded from a test
from generation import read_bandwidth

LANES = 8  # heads per block of the blocked layout: one AVX2 vector of float32


def heads_inner(
    q: torch.Tensor, k: torch.Tensor, v: torch.Tensor, written: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """``attend_written`` for ``q`` (hs, J), ``k``, ``v`` (L, hs, J): (hs, J), lse (J,)."""
    scores = (q * k).sum(1).masked_fill(~written[:, None], float("-inf"))  # (L, J)
    lse = scores.logsumexp(0)
    return ((scores - lse).exp()[:, None] * v).sum(0), lse


def blocked(
    q: torch.Tensor, k: torch.Tensor, v: torch.Tensor, written: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """``attend_written`` for ``q`` (J / 8, hs, 8), ``k``, ``v`` (J / 8, L, hs, 8):
    (J / 8, hs, 8), lse (J / 8, 8)."""
    scores = (q[:, None] * k).sum(2).masked_fill(~written[:, None], float("-inf"))
    lse = scores.logsumexp(1)  # (J / 8, 8)
    return ((scores - lse[:, None]).exp()[:, :, None] * v).sum(1), lse


def layouts(
    q: torch.Tensor, k: torch.Tensor, v: torch.Tensor
) -> dict[str, tuple[Callable[..., tuple[torch.Tensor, torch.Tensor]], tuple[torch.Tensor, ...]]]:
    """Each layout's attention and its (q, k, v) made contiguous, from ``q`` (J, 1, hs) and
    ``k``, ``v`` (J, L, hs) in the ``rows`` layout."""
    J, hs = k.size(0), k.size(-1)

    def inner(x: torch.Tensor) -> torch.Tensor:
        return x.permute(1, 2, 0).contiguous()  # (L, hs, J)

    def block(x: torch.Tensor) -> torch.Tensor:
        return x.view(J // LANES, LANES, -1, hs).permute(0, 2, 3, 1).contiguous()

    return {
        "rows": (attend_written, (q, k, v)),
        "heads_inner": (heads_inner, (inner(q)[0], inner(k), inner(v))),
        "blocked": (blocked, (block(q)[:, 0], block(k), block(v))),
    }


def in_rows(name: str, y: torch.Tensor) -> torch.Tensor:
    """A layout's output back in the ``rows`` layout (J, hs)."""
    if name == "heads_inner":
        return y.t()
    if name == "blocked":
        return y.permute(0, 2, 1).reshape(-1, y.size(1))
    return y.reshape(y.size(0), -1)


def main(argv: list[str] | None = None) -> dict[str, object]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--heads", type=int, default=8192, help="rows x heads (J)")
    parser.add_argument("--positions", type=int, default=105, help="cached positions read")
    parser.add_argument("--head-size", type=int, default=16)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--repeats", type=int, default=10, help="timed calls; their mean")
    parser.add_argument("--compile", choices=("on", "off"), default="on")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", action="store_true", help="print one JSON object last")
    args = parser.parse_args(argv)
    if args.heads % LANES:
        raise SystemExit(f"--heads must be a multiple of {LANES}, got {args.heads}")
    torch.set_num_threads(args.threads)
    gen = torch.Generator().manual_seed(args.seed)
    J, L, hs = args.heads, args.positions, args.head_size
    q = torch.randn(J, 1, hs, generator=gen)
    k, v = torch.randn(J, L, hs, generator=gen), torch.randn(J, L, hs, generator=gen)
    written = torch.arange(L) < L - 2  # the last block's unwritten positions, masked
    kv_bytes = 2 * J * L * hs * k.element_size()
    result: dict[str, object] = {"git_sha": git_sha(), "heads": J, "positions": L}
    result |= {"head_size": hs, "threads": args.threads, "compile": args.compile}
    reference = None
    with torch.inference_mode():
        for name, (attention, tensors) in layouts(q, k, v).items():
            run = torch.compile(attention, dynamic=False) if args.compile == "on" else attention
            y, _ = run(*tensors, written)  # compiles
            start = time.perf_counter()
            for _ in range(args.repeats):
                y, _ = run(*tensors, written)
            seconds = (time.perf_counter() - start) / args.repeats
            y = in_rows(name, y)
            reference = y if reference is None else reference
            result[f"{name}_ms"] = round(seconds * 1e3, 2)
            result[f"{name}_GBps"] = round(kv_bytes / seconds / 1e9, 2)
            result[f"{name}_max_abs_diff"] = float((y - reference).abs().max())
    result["read_bandwidth_GBps"] = round(read_bandwidth(torch.device("cpu")) / 1e9, 2)
    result["machine"] = machine()
    if args.json:
        print(json.dumps(result))
        return result
    print(f"{J} heads x {L} positions x {hs}, {args.threads} thread(s), compile {args.compile}")
    for name in ("rows", "heads_inner", "blocked"):
        print(
            f"{name:>12}: {result[f'{name}_ms']} ms, {result[f'{name}_GBps']} GB/s, "
            f"max |diff| {result[f'{name}_max_abs_diff']:.1e}"
        )
    print(f"read bandwidth: {result['read_bandwidth_GBps']} GB/s")
    print(machine_line(result["machine"]))
    return result


if __name__ == "__main__":
    main()
