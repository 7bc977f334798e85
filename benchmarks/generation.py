"""Time the cached sampler against the naive oracle and against the machine's own limits.

In one run, on one model, one set of random prompts and one machine:

- the *hardware*: memory read bandwidth (summing a buffer far larger than the caches) and the
  dense float32 matmul rate, at the same thread count as the samplers;
- the *oracle*: the reference algorithm (``sample(..., cached=False)``) on ``--naive-prompts
  x --naive-completions`` windows, teacher-forced on the cached sampler's samples of the same
  prompts (shared prompts included): the cached sampler must reproduce its logits on those very
  sequences (``max_abs_logit_diff``), and the oracle's own draws from them are compared token
  by token (``draws_differing``, ``samples_identical``). A free-running comparison is not a
  test of the cache: on near-flat logits float rounding decides a near-tie draw either way,
  and every later step then differs;
- the cached sampler at a *realistic grouping* (``--prompts`` prompts x ``--completions``
  completions each, what the benchmark app and ``chatemg-adapt`` ask for) and at ``--batch``
  prompts with one completion each: ``windows_per_s``, the ``roofline_windows_per_s`` that the
  analytic bytes and FLOPs per window (:mod:`chatemg.generators.decoding.cost`) allow at the
  measured bandwidth and matmul rate, ``efficiency`` = achieved / roofline, and ``speedup`` over the
  oracle per window;
- with ``--compile on`` (or ``auto``, where a grouping is large enough), the compiled
  static-shape step (:mod:`chatemg.generators.decoding.static_decoder`) at each grouping:
  ``compile_seconds``, what its first call takes beyond a compiled call, with inductor's disk
  cache empty (a fresh temporary folder: what a machine pays once), and ``warm_seconds``,
  the same after the in-process compile state is dropped with that disk cache filled (what
  every later process pays); ``windows_per_s`` is then the compiled step's;
- each step of ``--engines`` (by default the eager one, ``off``, and every installed engine:
  inductor, openvino, onnxruntime) at the realistic grouping, side by side in ``engines``,
  timed in rounds (every step's first call, then each step once a round, the best of
  ``--repeats`` rounds kept), so that another job's load falls on all of them alike:
  ``windows_per_s``, ``efficiency``, ``speedup`` over the oracle, ``over_inductor``,
  ``over_eager``, ``compile_seconds`` (first call minus best: inductor's with its disk cache
  empty, openvino's graph compile, onnxruntime's export and session), and
  ``max_abs_logit_diff`` against the oracle's
  teacher-forced logits, over the steps whose history is the one the oracle was forced on
  (``steps_compared`` of them: a row's steps after one of its draws came out otherwise, a
  near-tie that float rounding decided the other way, are other sequences).

``--joint`` measures the same for the model whose channels are drawn jointly
(``model.joint_channels``, ``generator=chatemg_joint``): the same transformer pass per step, then
the head once per channel (:mod:`chatemg.generators.decoding.sampling`); it decodes eagerly only,
so ``--engines`` is just ``off`` and ``--compile`` ``off``. Its plain twin (the same weights, every
channel drawn alone: today's sampler) is timed in the same rounds at the realistic grouping,
so that another job's load falls on both alike: ``plain_windows_per_s`` and
``joint_over_plain``, the joint draw's windows per second over the plain one's.

``--coupled`` measures the other joint draw, the copula of ``generator=chatemg_joint``
(:mod:`chatemg.generators.coupling`; a correlation of 0.1 between every two channels): the same
network and decoding step, only the draw's random numbers coupled, every engine; the same
model with the plain draw is timed in the same rounds (``plain_windows_per_s``,
``joint_over_plain``).

Weights are a random initialisation: the cost of sampling does not depend on training. The
machine's load average before and after is reported: another process on a shared core slows
multi-threaded small ops by up to 10x, so compare runs with similar loads (or ``--threads 1``).

    .venv/bin/python benchmarks/generation.py --json
    .venv/bin/python benchmarks/generation.py --compile on --json
    .venv/bin/python benchmarks/generation.py --engines --json  # no engines side by side
    .venv/bin/python benchmarks/generation.py --model chatemg_paper --device cuda --json
    .venv/bin/python benchmarks/generation.py --joint --engines --json  # the joint table
    .venv/bin/python benchmarks/generation.py --coupled --json  # the copula

Past measurements, the ones the sampler's design rests on among them: benchmarks/generation.md.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from collections.abc import Callable
from dataclasses import replace
from typing import Any

import torch

from chatemg.generators import PRESETS, CategoricalDraw, ChatEMG, CoupledDraw, preset, sample
from chatemg.generators.decoding.cost import (
    Grouping,
    roofline_windows_per_s,
    window_bytes,
    window_flops,
)
from chatemg.generators.decoding.engines import COMPILE_MODES, ENGINES, step_engine
from chatemg.generators.decoding.sampling import ChunkPlan, memory_budget
from chatemg.provenance import git_sha, machine


def _sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def _timed(run: Callable[[], object], device: torch.device) -> tuple[float, object]:
    """Seconds for one call of ``run`` (synchronising a GPU), and what it returned."""
    _sync(device)
    start = time.perf_counter()
    result = run()
    _sync(device)
    return time.perf_counter() - start, result


def _best(run: Callable[[], object], device: torch.device, repeats: int) -> float:
    return min(_timed(run, device)[0] for _ in range(repeats))


def read_bandwidth(device: torch.device, repeats: int = 5) -> float:
    """Bytes per second read by summing a float32 buffer of 256 MiB (CPU; 2 GiB on a GPU),
    far past any processor cache."""
    n = (512 if device.type == "cuda" else 64) << 20
    x = torch.ones(n, device=device)
    seconds = _best(lambda: x.sum(), device, repeats)
    return n * x.element_size() / seconds


def matmul_rate(device: torch.device, repeats: int = 5) -> float:
    """FLOP/s of a dense float32 square matmul (1024 on CPU, 8192 on a GPU)."""
    n = 8192 if device.type == "cuda" else 1024
    a, b = torch.randn(n, n, device=device), torch.randn(n, n, device=device)
    seconds = _best(lambda: a @ b, device, repeats)
    return 2 * n**3 / seconds


def _rates(entry: dict[str, Any], suffix: str = "") -> dict[str, object]:
    """One grouping's measured and roofline rates, rounded, keys ending in ``suffix``."""
    digits = {"windows_per_s": 2, "roofline_windows_per_s": 2, "efficiency": 3, "speedup": 1}
    digits |= {"bytes_per_window": None, "flops_per_window": None}
    rates: dict[str, object] = {f"{k}{suffix}": round(entry[k], d) for k, d in digits.items()}
    compile_times = {
        f"{k}{suffix}": None if entry[k] is None else round(entry[k], 2)
        for k in ("compile_seconds", "warm_seconds")
    }  # None: the eager step, nothing compiled
    layout = {f"bound{suffix}": entry["bound"], f"chunk{suffix}": entry["chunk"]}
    return rates | compile_times | layout


def _beside_plain(
    plain: dict[str, Any] | None, engines: dict[str, dict[str, Any]]
) -> dict[str, object]:
    """``--joint``: the plain twin's windows per second in the same rounds as the joint
    model's eager step, and the joint one's over it (nothing without ``--joint``)."""
    if plain is None or "off" not in engines:
        return {}
    plain_rate = plain["grouping"].windows / plain["seconds"]
    joint_rate = engines["off"]["windows_per_s"]
    return {
        "plain_windows_per_s": round(plain_rate, 2),
        "joint_over_plain": round(joint_rate / plain_rate, 3),
    }


def _drop_compiled() -> None:
    """Forget every compiled graph and inductor's in-memory caches, as a fresh process would
    start (torch's own ``fresh_cache`` clears the same); the disk cache stays."""
    import torch._inductor.utils

    torch.compiler.reset()
    torch._inductor.utils.clear_caches()


def main(argv: list[str] | None = None) -> dict[str, object]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", choices=sorted(PRESETS), default="chatemg")
    parser.add_argument("--prompts", type=int, default=16, help="realistic grouping: prompts")
    parser.add_argument("--completions", type=int, default=16, help="... completions each")
    parser.add_argument("--batch", type=int, default=8, help="prompts, one completion each")
    parser.add_argument("--naive-prompts", type=int, default=2, help="oracle run: prompts")
    parser.add_argument("--naive-completions", type=int, default=4, help="... completions each")
    parser.add_argument("--prompt", type=int, default=150, help="prompt length (steps)")
    parser.add_argument("--length", type=int, default=256, help="completed length (steps)")
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--threads", type=int, default=None, help="torch intra-op threads")
    parser.add_argument("--repeats", type=int, default=2, help="cached runs; the best is kept")
    parser.add_argument("--max-cache-bytes", type=int, default=1 << 30)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--weight-std",
        type=float,
        default=None,
        help="redraw every weight matrix from N(0, std): init logits are near-flat, so a "
        "logit difference means more on sharper weights (e.g. 0.1)",
    )
    parser.add_argument(
        "--compile",
        choices=COMPILE_MODES,
        default="off",
        help="the cache's decoding step (sample's compile): off, the eager one; an engine's "
        "name, the static one on that engine; auto, compiled where a grouping repays it",
    )
    parser.add_argument(
        "--engines",
        nargs="*",
        choices=("off", *ENGINES),
        default=None,
        help="steps timed side by side at the realistic grouping (default: off, the eager one, "
        "and every installed engine that runs on the device; none when given no names)",
    )
    parser.add_argument(
        "--joint",
        action="store_true",
        help="the model with the channels of a step drawn jointly (model.joint_channels; "
        "eager decoding only)",
    )
    parser.add_argument(
        "--coupled",
        action="store_true",
        help="the channels of a step drawn through a Gaussian copula (generator=chatemg_joint)",
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object last")
    args = parser.parse_args(argv)
    if args.joint and args.coupled:
        parser.error("--joint and --coupled are two joint draws: time one a run")
    if args.joint:
        if args.compile != "off" or set(args.engines or ()) - {"off"}:
            parser.error("--joint decodes with the eager step only: --compile off, --engines off")
        args.engines = ["off"] if args.engines is None else args.engines
    if args.engines is None:
        on_cpu = torch.device(args.device).type == "cpu"
        runs_here = [n for n, e in ENGINES.items() if (on_cpu or not e.cpu_only) and e.installed()]
        args.engines = ["off", *runs_here]

    if args.threads is not None:
        torch.set_num_threads(args.threads)
    device = torch.device(args.device)
    torch.manual_seed(args.seed)
    config = preset(
        args.model,
        block_size=max(args.length, PRESETS[args.model].block_size),
        joint_channels=args.joint,
    )
    model = ChatEMG(config)
    if args.weight_std is not None:
        with torch.no_grad():
            for p in model.parameters():
                if p.dim() >= 2:
                    p.normal_(0.0, args.weight_std)
    model = model.to(device).eval()
    plain = None  # --joint: its plain twin, timed beside it
    if args.joint:
        plain = ChatEMG(replace(config, joint_channels=False))
        plain.load_state_dict(model.state_dict(), strict=False)  # all but the joint table
        plain = plain.to(device).eval()

    def prompts(n: int) -> torch.Tensor:
        shape = (n, args.prompt, config.n_channels)
        return torch.randint(0, config.vocab_size, shape, generator=draws())

    def draws() -> torch.Generator:
        return torch.Generator().manual_seed(args.seed)

    n = config.n_channels  # --coupled: every two channels correlate 0.1
    coupling = torch.full((n, n), 0.1, dtype=torch.float64).fill_diagonal_(1.0)
    the_draw = CoupledDraw(correlation=coupling) if args.coupled else CategoricalDraw()

    def cached(
        grouping: Grouping,
        return_logits: bool = False,
        compile: str = args.compile,
        network: ChatEMG = model,
        draw: CategoricalDraw = the_draw,
    ) -> object:
        return sample(
            network, prompts(grouping.prompts), args.length, draw, generator=draws(),
            return_outputs=return_logits, n_per_prompt=grouping.completions,
            max_cache_bytes=args.max_cache_bytes, compile=compile,
        )  # fmt: skip

    def timed(grouping: Grouping, compile: str = args.compile) -> dict[str, Any]:
        """The grouping's first call (warm-up: pages, kernels, compiles) and its best."""

        def run() -> object:
            return cached(grouping, compile=compile)

        first = _timed(run, device)[0]
        return {"grouping": grouping, "seconds": _best(run, device, args.repeats), "first": first}

    def side_by_side_times(grouping: Grouping) -> dict[str, dict[str, Any]]:
        """Each of ``--engines``'s first call, then rounds of one call each: the best kept."""

        def run(engine: str) -> float:
            if engine == "plain":  # --joint: the plain twin; --coupled: the plain draw; eager
                twin = plain if plain is not None else model
                return _timed(
                    lambda: cached(grouping, compile="off", network=twin, draw=CategoricalDraw()),
                    device,
                )[0]
            return _timed(lambda: cached(grouping, compile=engine), device)[0]

        beside_plain = plain is not None or args.coupled
        names = [*args.engines, *(["plain"] if beside_plain else [])]
        times = {engine: {"grouping": grouping, "first": run(engine)} for engine in names}
        rounds = [{engine: run(engine) for engine in names} for _ in range(args.repeats)]
        for engine, entry in times.items():
            entry["seconds"] = min(r[engine] for r in rounds)
        return times

    def compiles(grouping: Grouping) -> bool:
        return step_engine(args.compile, grouping.windows * (args.length - args.prompt), device)

    load_before = os.getloadavg()[0]
    hardware = [(read_bandwidth(device), matmul_rate(device))]
    if args.compile != "off" or "inductor" in args.engines:  # cold: a disk cache of its own
        os.environ["TORCHINDUCTOR_CACHE_DIR"] = tempfile.mkdtemp(prefix="chatemg-inductor-")

    groupings = {"realistic": Grouping(args.prompts, args.completions)}
    groupings["batch"] = Grouping(args.batch, 1)
    measured = {name: timed(grouping) for name, grouping in groupings.items()}
    engines = side_by_side_times(groupings["realistic"])
    beside = engines.pop("plain", None)  # --joint, --coupled: the plain draw's round times
    hardware.append((read_bandwidth(device), matmul_rate(device)))
    bandwidth = max(b for b, _ in hardware)
    flop_rate = max(f for _, f in hardware)
    if any(compiles(g) for g in groupings.values()):
        _drop_compiled()
        for entry in measured.values():  # warm: compiled again from the disk cache
            entry["warm"] = _timed(lambda g=entry["grouping"]: cached(g), device)[0]
    for entry in measured.values():
        compiled = compiles(entry["grouping"])
        entry["compile_seconds"] = entry["first"] - entry["seconds"] if compiled else None
        entry["warm_seconds"] = entry["warm"] - entry["seconds"] if compiled else None

    oracle = Grouping(args.naive_prompts, args.naive_completions)
    cached_tokens, cached_logits = cached(oracle, return_logits=True)

    def naive() -> object:  # teacher-forced on the cached samples: the very same sequences
        return sample(
            model, prompts(oracle.prompts), args.length, the_draw, cached=False,
            generator=draws(), return_outputs=True, n_per_prompt=oracle.completions,
            forced=cached_tokens,
        )  # fmt: skip

    naive_s, (naive_tokens, naive_logits) = _timed(naive, device)
    naive_windows_per_s = oracle.windows / naive_s

    budget = memory_budget(device, args.max_cache_bytes)
    for entry in [*measured.values(), *engines.values()]:
        grouping: Grouping = entry["grouping"]
        plan = ChunkPlan.fit(
            config, args.prompt, args.length, grouping.prompts, grouping.completions,
            model.n_outputs, budget,
        )  # fmt: skip
        chunk = plan.prompts * plan.completions
        decoded = Grouping(grouping.prompts, grouping.completions, plan.completions)
        nbytes = window_bytes(config, args.prompt, args.length, decoded, chunk)
        flops = window_flops(config, args.prompt, args.length, decoded)
        roofline = roofline_windows_per_s(nbytes, flops, bandwidth, flop_rate)
        achieved = grouping.windows / entry["seconds"]
        entry.update(
            windows_per_s=achieved,
            roofline_windows_per_s=roofline,
            efficiency=achieved / roofline,
            speedup=achieved / naive_windows_per_s,
            bytes_per_window=nbytes,
            flops_per_window=flops,
            bound="memory" if nbytes / bandwidth >= flops / flop_rate else "compute",
            chunk=f"{plan.prompts} prompts x {plan.completions} completions",
        )
    realistic, batch = measured["realistic"], measured["batch"]
    side_by_side: dict[str, dict[str, object]] = {}
    for engine, entry in engines.items():
        tokens, logits = cached(oracle, return_logits=True, compile=engine)
        # a step's logits are compared where its whole history is the one the oracle was
        # forced on: up to each row's first draw that differs (a near-tie rounded the other way)
        drawn_apart = (tokens != cached_tokens)[:, args.prompt :].any(dim=-1)  # (rows, steps)
        same_history = drawn_apart.cumsum(dim=1) - drawn_apart.long() == 0
        side_by_side[engine] = {
            "windows_per_s": round(entry["windows_per_s"], 2),
            "efficiency": round(entry["efficiency"], 3),
            "speedup": round(entry["speedup"], 1),
            "compile_seconds": None
            if engine == "off"
            else round(entry["first"] - entry["seconds"], 2),
            "max_abs_logit_diff": float((naive_logits - logits).abs()[same_history].max()),
            "steps_compared": round(float(same_history.float().mean()), 3),
            "samples_identical": bool(torch.equal(naive_tokens, tokens)),
        }
    for base, name in (("inductor", "over_inductor"), ("off", "over_eager")):
        for engine, entry in engines.items():
            if base in engines:
                ratio = entry["windows_per_s"] / engines[base]["windows_per_s"]
                side_by_side[engine][name] = round(ratio, 2)

    result: dict[str, object] = {
        "model": args.model,
        "joint_channels": args.joint,
        "coupled": args.coupled,
        "params": model.num_params(),
        "prompt": args.prompt,
        "length": args.length,
        "cache_dtype": "float32",
        "grouping": f"{args.prompts} prompts x {args.completions} completions",
        **_rates(realistic),
        "batch": args.batch,
        **_rates(batch, "_batch"),
        "read_bandwidth_GBps": round(bandwidth / 1e9, 2),
        "matmul_GFLOPps": round(flop_rate / 1e9, 1),
        "hardware_spread": "best of the measurements before and after the samplers",
        "naive_grouping": f"{oracle.prompts} prompts x {oracle.completions} completions",
        "naive_s": round(naive_s, 3),
        "naive_windows_per_s": round(naive_windows_per_s, 4),
        "max_abs_logit_diff": float((naive_logits - cached_logits).abs().max()),
        "max_abs_logit": float(naive_logits.abs().max()),
        "samples_identical": bool(torch.equal(naive_tokens, cached_tokens)),
        "draws_differing": int((naive_tokens != cached_tokens).sum()),
        "weight_std": args.weight_std,
        "naive_timed": "one full run",
        "cached_timed": f"best of {args.repeats} after one warm-up run",
        "compile": args.compile,
        "engines": side_by_side,
        **_beside_plain(beside, engines),
        "load_average_1min": [round(load_before, 2), round(os.getloadavg()[0], 2)],
        "device": str(device),
        "torch": torch.__version__,
        "torch_threads": torch.get_num_threads(),
        "git_sha": git_sha(),
        "machine": machine(),
    }
    if args.json:
        print(json.dumps(result))
    else:
        for key, value in result.items():
            print(f"{key:>30}: {value}")
    return result


if __name__ == "__main__":
    main()
