"""Time the small CPU kernels the sampler, the decoder and the classifiers were built around.

Each pair is the code's choice beside the one it was chosen over, at the sizes it runs at
(the ``chatemg`` preset's decoding step at a chunk of 8 prompts x 16 completions, the
transformer classifier's attention), timed in interleaved rounds (one call of each a round,
after a warm-up call of each, so that another job's load falls on both alike) and the best of
``--repeats`` rounds kept, in milliseconds (``_ms``: the choice's, the alternative's) and as a
ratio (``_ratio``: the alternative's time over the choice's, so above 1 the choice is faster):

- ``kth``: the ``--k``-th largest of each of ``--rows`` rows of ``--vocab`` logits (top-k's
  threshold in ``draws.sample_next``): ``torch.topk`` against numpy's introselect
  (``np.partition``) on one thread, and ``draws.kth_largest`` itself (the rows split over
  torch's intra-op threads where there are enough);
- ``keep``: top-k's 0/1 keep factor over the (rows, vocab) logits as float arithmetic
  (``sign``, as ``sample_next`` computes it) against a boolean mask's compare and fill;
- ``gelu``: ``tanh`` against ``sigmoid`` over a step's MLP activations, and the decoder's
  in-place four-op GELU (``decoder._gelu_tanh_``) against ``F.gelu(x, approximate="tanh")``;
- ``attention``: one query per row over ``--positions`` keys, ``--attention-rows`` rows x 4
  heads of 16 numbers: PyTorch's fused CPU flash kernel (``attention.attend``) against the
  two batched matmuls (scores, then values) alone, without their softmax;
- ``head_width``: the transformer classifier's attention forward and backward (64 windows of
  256 steps, 4 heads): the fused kernel on heads of 8 numbers against the same heads
  zero-padded to 16 (``TransformerClassifier.min_head_width``, ``transformer.attend_padded``);
- ``lda`` (``--lda``): scikit-learn's shrinkage LDA (``solver="lsqr"``, ``shrinkage="auto"``)
  against ``ShrinkageLDA`` (the same estimate solved by Cholesky) and the ``svd`` solver, on
  ``--lda-windows`` windows of 2048 features (256 steps x 8 channels), one fit each.

    .venv/bin/python benchmarks/kernels.py --json
    .venv/bin/python benchmarks/kernels.py --lda --json

Measured numbers: benchmarks/kernels.md.
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable

import numpy as np
import torch
from torch.nn import functional as F

from chatemg.classifiers import ShrinkageLDA
from chatemg.generators.decoding.attention import attend
from chatemg.generators.decoding.decoder import _gelu_tanh_
from chatemg.generators.decoding.draws import kth_largest
from chatemg.provenance import git_sha, machine, result_text


def best_ms(*calls: Callable[[], object], repeats: int) -> list[float]:
    """Each call's best time in milliseconds over ``repeats`` rounds of one call each, after
    one untimed call of each."""
    for call in calls:
        call()
    best = [float("inf")] * len(calls)
    for _ in range(repeats):
        for i, call in enumerate(calls):
            started = time.perf_counter()
            call()
            best[i] = min(best[i], time.perf_counter() - started)
    return [b * 1e3 for b in best]


def one_thread(call: Callable[[], object]) -> Callable[[], object]:
    def run() -> object:
        threads = torch.get_num_threads()
        torch.set_num_threads(1)
        try:
            return call()
        finally:
            torch.set_num_threads(threads)

    return run


def record(result: dict, name: str, choice: float, alternative: float) -> None:
    """``name``'s two times and the alternative's over the choice's."""
    result[f"{name}_ms"] = [round(choice, 4), round(alternative, 4)]
    result[f"{name}_ratio"] = round(alternative / choice, 2)


def pair(
    result: dict, name: str, choice: Callable[[], object], alternative: Callable[[], object],
    repeats: int,
) -> None:  # fmt: skip
    """The choice and its alternative timed side by side (:func:`best_ms`), recorded."""
    record(result, name, *best_ms(choice, alternative, repeats=repeats))


def sampler(args: argparse.Namespace, gen: torch.Generator, result: dict) -> None:
    logits = torch.randn(args.rows, args.vocab, generator=gen)

    def topk() -> torch.Tensor:
        return torch.topk(logits, args.k, dim=-1, sorted=False).values.amin(-1, keepdim=True)

    def partition() -> np.ndarray:
        return np.partition(logits.numpy(), -args.k, axis=-1)[:, -args.k, None]

    assert torch.equal(topk(), torch.from_numpy(partition()))
    topk_ms, partition_ms, threaded_ms = best_ms(
        one_thread(topk), partition, lambda: kth_largest(logits, args.k), repeats=args.repeats
    )
    result["kth_topk_us_per_row"] = round(topk_ms * 1e3 / args.rows, 2)
    record(result, "kth_partition_vs_topk", partition_ms, topk_ms)
    record(result, "kth_threaded_vs_partition", threaded_ms, partition_ms)

    threshold = kth_largest(logits, args.k)

    def sign() -> torch.Tensor:
        return logits.sub(threshold).sign_().add_(1).clamp_(max=1)

    def mask() -> torch.Tensor:
        return logits.masked_fill(logits < threshold, 0.0).masked_fill_(logits >= threshold, 1.0)

    assert torch.equal(sign(), mask())
    pair(result, "keep_sign_vs_mask", sign, mask, args.repeats)


def decoder_ops(args: argparse.Namespace, gen: torch.Generator, result: dict) -> None:
    x = torch.randn(2, args.rows, 256, generator=gen)  # 2 branches x rows x the MLP's 4 x 64
    pair(result, "sigmoid_vs_tanh", lambda: torch.sigmoid(x), lambda: torch.tanh(x), args.repeats)
    torch.testing.assert_close(_gelu_tanh_(x.clone()), F.gelu(x, approximate="tanh"))
    pair(
        result, "gelu_four_ops_vs_fused",
        lambda: _gelu_tanh_(x.clone()), lambda: F.gelu(x, approximate="tanh"), args.repeats,
    )  # fmt: skip

    rows, length = args.attention_rows, args.positions
    q = torch.randn(rows, 4, 1, 16, generator=gen)
    k, v = (torch.randn(rows, 4, length, 16, generator=gen) for _ in range(2))
    kt = k.transpose(-1, -2)

    def matmuls() -> torch.Tensor:
        return torch.matmul(torch.matmul(q, kt), v)

    with torch.inference_mode():
        pair(result, "attention_fused_vs_matmuls", lambda: attend(q, k, v), matmuls, args.repeats)


def head_width(args: argparse.Namespace, gen: torch.Generator, result: dict) -> None:
    q, k, v = (torch.randn(64, 4, 256, 8, generator=gen, requires_grad=True) for _ in range(3))

    def narrow() -> None:
        F.scaled_dot_product_attention(q, k, v).sum().backward()

    def padded() -> None:  # transformer.attend_padded's pass: pad, attend, cut the padding off
        wide = (F.pad(t, (0, 8)) for t in (q, k, v))
        F.scaled_dot_product_attention(*wide, scale=8**-0.5)[..., :8].sum().backward()

    pair(result, "heads_16_vs_8", padded, narrow, args.repeats)


def lda(args: argparse.Namespace, result: dict) -> None:
    from sklearn.discriminant_analysis import LinearDiscriminantAnalysis

    rng = np.random.default_rng(0)
    y = np.arange(args.lda_windows) % 3
    x = rng.normal(size=(args.lda_windows, 2048)) + y[:, None] * 0.05
    fits = {
        "cholesky": lambda: ShrinkageLDA("auto").fit(x, y),
        "lsqr": lambda: LinearDiscriminantAnalysis(solver="lsqr", shrinkage="auto").fit(x, y),
        "svd": lambda: LinearDiscriminantAnalysis(solver="svd").fit(x, y),
    }
    seconds = {}
    for name, fit in fits.items():
        started = time.perf_counter()
        fit()
        seconds[name] = time.perf_counter() - started
    result["lda_fit_s"] = {name: round(s, 2) for name, s in seconds.items()}
    result["lda_lsqr_over_cholesky"] = round(seconds["lsqr"] / seconds["cholesky"], 1)


def main(argv: list[str] | None = None) -> dict[str, object]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rows", type=int, default=1024, help="rows of logits (R)")
    parser.add_argument("--vocab", type=int, default=1000, help="logits per row (V)")
    parser.add_argument("--k", type=int, default=200, help="top-k's k")
    parser.add_argument("--attention-rows", type=int, default=2048)
    parser.add_argument("--positions", type=int, default=54, help="keys each query reads")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=10, help="interleaved rounds")
    parser.add_argument("--lda", action="store_true", help="also time the LDA fits (seconds)")
    parser.add_argument("--lda-windows", type=int, default=300)
    parser.add_argument("--json", action="store_true", help="print one JSON object last")
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    gen = torch.Generator().manual_seed(0)
    result: dict[str, object] = {"benchmark": "kernels", "git_sha": git_sha()}
    result |= {"threads": args.threads, "repeats": args.repeats, "rows": args.rows}
    result |= {"vocab": args.vocab, "k": args.k, "positions": args.positions}
    result["machine_before"] = machine()
    sampler(args, gen, result)
    decoder_ops(args, gen, result)
    head_width(args, gen, result)
    if args.lda:
        lda(args, result)
    result["machine"] = machine()
    print(json.dumps(result) if args.json else result_text(result, 28))
    return result


if __name__ == "__main__":
    main()
