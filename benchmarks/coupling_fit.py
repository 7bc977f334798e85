"""What a Gaussian copula passes on of the real cross-channel correlation of changes.

No network, no training: for each intent, on the validation split of a scenario's generator pool
(``--validate``, as ``generator_quality.py`` splits it), the copula of
:mod:`chatemg.generators.coupling` is fitted on the fit part's chunks two ways, at the
normal-score correlation of their changes (ranks within each chunk, ties broken at random) and
by NORTA (``fit_coupling``). Each is then sent through the *held-out* continuations' own
one-step changes (per window and channel, the empirical quantile at the copula's uniforms) and
the mean cross-channel correlation of the changes made (``fidelity.cross_corr_changes``) is
printed beside the real one of the same continuations (and of every held-out window) and the
pool's (its chunks, and ``--pool-windows`` windows cut from them as the held-out ones are). A
generator whose marginals were exactly the real ones would correlate its changes as the copula
column does: the ceiling of a pool-fitted copula, apart from what the network's marginals cost.

    CHATEMG_DATA_DIR=/work/shared/data python benchmarks/coupling_fit.py --validate condition
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
from scipy.special import ndtr, ndtri

sys.path.insert(0, str(Path(__file__).parent))
from chatemg.generators import change_correlation, fit_coupling
from chatemg.generators.scoring.fidelity import continuation_fidelity
from chatemg.intents import INTENTS, Intent
from chatemg.protocol.windows import intent_chunks
from chatemg.provenance import git_sha, machine
from chatemg.recording import RecordingSet
from generator_quality import heldout_windows, validation_data


def normal_scores(changes: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """(M, C) normal scores of one chunk's changes, ranked per channel, ties at random."""
    jittered = changes + 0.9 * rng.random(changes.shape)  # integer changes keep their order
    ranks = jittered.argsort(axis=0).argsort(axis=0)
    return ndtri((ranks + 0.5) / len(changes))


def through_marginals(
    correlation: np.ndarray, changes: np.ndarray, rng: np.random.Generator
) -> np.ndarray:
    """(W, S, C) changes with each window's own per-channel marginals, coupled by the copula."""
    factor = np.linalg.cholesky(correlation)
    made = np.empty_like(changes)
    for w, window in enumerate(changes):
        u = ndtr(rng.standard_normal(window.shape) @ factor.T)
        ordered = np.sort(window, axis=0)
        index = np.minimum((u * len(window)).astype(np.int64), len(window) - 1)
        made[w] = np.take_along_axis(ordered, index, axis=0)
    return made


def cross_corr(changes: np.ndarray, prompt: int) -> float:
    """``cross_corr_changes`` of windows rebuilt from a prompt's last value and ``changes``."""
    start = np.zeros((len(changes), prompt, changes.shape[2]))
    windows = np.concatenate([start, np.cumsum(changes, axis=1)], axis=1)
    return float(continuation_fidelity(windows, windows[:, None], prompt)["cross_corr_changes"])


def continuations(
    recordings: RecordingSet, intent: Intent, n: int | None, args: argparse.Namespace
) -> float:
    """``cross_corr_changes`` of the real continuations of ``n`` windows (None: every one) cut
    from ``recordings`` as the held-out ones are: the measure's own window, not a chunk's."""
    windows = heldout_windows(recordings, intent, n or 1 << 30, args.length, args.seed)
    return cross_corr(np.diff(windows[:, args.prompt - 1 :].astype(float), axis=1), args.prompt)


def main(argv: list[str] | None = None) -> dict[str, object]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--validate", default="condition", metavar="SCENARIO")
    parser.add_argument("--experiment", default="public")
    parser.add_argument("--windows", type=int, default=40, help="held-out windows per intent")
    parser.add_argument(
        "--pool-windows", type=int, default=400, help="pool windows cut as the held-out ones"
    )
    parser.add_argument("--prompt", type=int, default=150)
    parser.add_argument("--length", type=int, default=256)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    _, fit, heldout, dataset = validation_data(args.experiment, args.validate, args.seed)
    rng = np.random.default_rng(args.seed)
    rows: dict[str, dict[str, float]] = {}
    for intent in INTENTS:
        chunks = [c for r in fit for c in intent_chunks(r, intent, args.length + 1)]
        scores = [normal_scores(np.diff(c.astype(float), axis=0), rng) for c in chunks]
        by_scores = np.corrcoef(np.concatenate(scores).T)
        by_norta = fit_coupling(chunks, args.seed)
        real = heldout_windows(heldout, intent, args.windows, args.length, args.seed)
        changes = np.diff(real[:, args.prompt - 1 :].astype(float), axis=1)
        off = ~np.eye(len(by_norta), dtype=bool)
        rows[intent.label] = {
            "real": round(cross_corr(changes, args.prompt), 3),
            "real_all_windows": round(continuations(heldout, intent, None, args), 3),
            "pool": round(float(change_correlation(chunks)[off].mean()), 3),
            "pool_windows": round(continuations(fit, intent, args.pool_windows, args), 3),
            "copula_normal_scores": round(
                cross_corr(through_marginals(by_scores, changes, rng), args.prompt), 3
            ),
            "copula_norta": round(
                cross_corr(through_marginals(by_norta, changes, rng), args.prompt), 3
            ),
            "norta_normal_correlation": round(float(by_norta[off].mean()), 3),
        }
    summary = {
        "dataset": dataset,
        "validate": args.validate,
        "fit_subjects": sorted({r.subject for r in fit}),
        "heldout_subjects": sorted({r.subject for r in heldout}),
        "git_sha": git_sha(),
        "machine": machine(),
        "intents": rows,
    }
    print(json.dumps(summary))
    return summary


if __name__ == "__main__":
    main()
