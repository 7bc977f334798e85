"""Why shrinkage LDA loses with synthetic windows: a factorial refit on stored windows.

The synthetic method fits LDA on the support windows plus ``n_synthetic`` windows per intent.
That changes two things at once - the class means and the pooled within-class covariance LDA
whitens with - and with them the weight of the extra windows against ~100-160 real ones and
the Ledoit-Wolf shrinkage, which falls as windows are added. This benchmark takes them apart
without training or sampling: per intent-inferral recording (the oracle split's, so that the
oracle's held-out real windows exist) it refits LDA on the flattened scaled windows with

- **means x covariance**: class means (and priors) from the real support windows or from real +
  extra, crossed with the covariance from real or from real + extra (real / real is Self, both
  from real + extra the synthetic method);
- **a weight dial**: the extra windows at 0.1, 0.3, 1 and 3 x the weight of a real window (a
  per-intent draw of that share for a weight below 1, each window repeated for 3), means and
  covariance both from real + extra;
- **fixed shrinkage** 0.1 / 0.5 / 0.9 beside Ledoit-Wolf, for Self and for real + extra;

for three sources of extra windows: ChatEMG (the run's own windows, read back from its store),
persistence (each prompt's last value held: the trivial generator) and the oracle (held-out
real single-intent windows of the same recording). It logs Ledoit-Wolf's shrinkage intensity
(real, real + extra) and the extra windows' within-class variance over the real ones'. Every
cell is scored on the oracle split's test windows (all, and single-intent), averaged over a
subject's recordings, then compared with Self over subjects (Hodges-Lehmann shift, exact
interval). One JSON line per source, then a Markdown table with ``--markdown``:

    CHATEMG_DATA_DIR=... python benchmarks/lda_factorial.py --scenario condition \\
        --store STORE --keys '{"all": {"relax": KEY, "open": KEY, "close": KEY}}' --markdown

or, with ``--sweep SWEEP_ID`` (and ``--tracking-uri``) instead of ``--store`` and ``--keys``,
the keys and store of that sweep's synthetic ChatEMG run of the scenario
(:func:`chatemg.bench.stored.sweep_generators`).
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy.linalg import cho_factor, cho_solve
from sklearn.covariance import ledoit_wolf
from sklearn.preprocessing import StandardScaler

from chatemg.bench.cell import scored_recordings
from chatemg.bench.job import cell_spec
from chatemg.bench.methods import SelfMethod, per_intent_drawn
from chatemg.bench.sources import job_data
from chatemg.bench.spec import CellSpec, QueryMode, ScoredRecording
from chatemg.bench.stored import StoredSynthesis, add_store_arguments, stored_from
from chatemg.classifiers import ShrinkageLDA, flatten_scaled
from chatemg.config import compose_job
from chatemg.generators import Persistence
from chatemg.intents import INTENTS
from chatemg.protocol.scenarios import make_folds
from chatemg.protocol.windows import Windows
from chatemg.provenance import git_sha, machine
from chatemg.stats import hodges_lehmann
from chatemg.synthesis import synthesize

WEIGHTS = (0.1, 0.3, 1.0, 3.0)
FIXED_SHRINKAGE = (0.1, 0.5, 0.9)
SELF = "means real, covariance real (Self)"


@dataclass(frozen=True)
class Fit:
    """An LDA's parts: class means, priors and the pooled covariance it whitens with (its
    Cholesky factor kept, as every cell that borrows the covariance solves with it)."""

    means: np.ndarray
    priors: np.ndarray
    covariance: np.ndarray
    factor: tuple[np.ndarray, bool]

    @classmethod
    def of(cls, features: np.ndarray, y: np.ndarray, shrinkage: float | str) -> Fit:
        model = ShrinkageLDA(shrinkage).fit(features, y)
        factor = cho_factor(model.covariance_, lower=True)
        return cls(model.means_, model.priors_, model.covariance_, factor)

    def predict(self, covariance_from: Fit, x: np.ndarray) -> np.ndarray:
        """Intents of windows ``x`` (features) by the LDA with these means and priors and
        ``covariance_from``'s covariance."""
        coef = cho_solve(covariance_from.factor, self.means.T).T
        intercept = -0.5 * np.sum(self.means * coef, axis=1) + np.log(self.priors)
        return np.argmax(x @ coef.T + intercept, axis=1)


def weighted(windows: Windows, weight: float, seed: int) -> Windows:
    """``windows`` at ``weight`` x a real window's: a per-intent draw of that share below 1,
    each window repeated ``weight`` times above (whole weights)."""
    if weight < 1:
        per_intent = np.bincount(windows.y).max()
        return per_intent_drawn(windows, max(1, round(weight * per_intent)), seed)
    index = np.repeat(np.arange(len(windows)), int(weight))
    return Windows(windows.x[index], windows.y[index], windows.ends[index])


def lw_intensity(features: np.ndarray, y: np.ndarray) -> float:
    """Ledoit-Wolf's shrinkage intensity, per intent on standardised features as the
    classifier estimates it, weighted by the intents' shares."""
    shares = np.bincount(y) / len(y)
    return float(
        sum(
            share * ledoit_wolf(StandardScaler().fit_transform(features[y == k]))[1]
            for k, share in enumerate(shares)
            if share > 0
        )
    )


def variance_ratio(
    extra: np.ndarray, extra_y: np.ndarray, real: np.ndarray, y: np.ndarray
) -> float:
    """Mean over intents of the extra windows' mean within-intent feature variance over the
    real support windows'."""
    ratios = [
        extra[extra_y == k].var(axis=0).mean() / real[y == k].var(axis=0).mean()
        for k in np.unique(y)
    ]
    return float(np.mean(ratios))


def extra_windows(
    source: str, item: ScoredRecording, spec: CellSpec, stored: StoredSynthesis | None
) -> Windows:
    """The recording's extra windows of ``source`` (module doc)."""
    if source == "chatemg":
        return stored.windows(item, spec)
    if source == "persistence":
        generators = {intent: Persistence() for intent in INTENTS}
        return synthesize(
            item.recording, generators, spec.n_synthetic, spec.window.length,
            spec.prompt_length, item.seed, support_seconds=spec.support_seconds,
        )  # fmt: skip
    return per_intent_drawn(item.extra, spec.n_synthetic, item.seed)


def recording_cells(
    item: ScoredRecording, spec: CellSpec, source: str, stored: StoredSynthesis | None
) -> Iterator[dict[str, object]]:
    """Every cell's accuracy (all and single-intent test windows) on one recording."""
    support, test = item.split.support, item.query
    real, real_y = flatten_scaled(support.x), support.y
    x, y, pure = flatten_scaled(test.x), test.y, item.pure
    extra = extra_windows(source, item, spec, stored)

    def scored(cell: str, means: Fit, covariance: Fit) -> dict[str, object]:
        correct = means.predict(covariance, x) == y
        return {
            "subject": item.recording.subject, "recording": item.recording.id, "cell": cell,
            "accuracy": float(correct.mean()), "accuracy_pure": float(correct[pure].mean()),
        }  # fmt: skip

    def both(windows: Windows) -> tuple[np.ndarray, np.ndarray]:
        return np.concatenate([real, flatten_scaled(windows.x)]), np.concatenate(
            [real_y, windows.y]
        )

    alone = Fit.of(real, real_y, "auto")
    mixed = Fit.of(*both(extra), "auto")
    yield scored(SELF, alone, alone)
    yield scored("means real + extra, covariance real", mixed, alone)
    yield scored("means real, covariance real + extra", alone, mixed)
    yield scored("means real + extra, covariance real + extra (the method)", mixed, mixed)
    for weight in WEIGHTS:
        dialled = Fit.of(*both(weighted(extra, weight, item.seed)), "auto")
        yield scored(f"weight {weight:g} x real, both from real + extra", dialled, dialled)
    for shrinkage in FIXED_SHRINKAGE:
        fixed_alone = Fit.of(real, real_y, shrinkage)
        fixed_mixed = Fit.of(*both(extra), shrinkage)
        yield scored(f"shrinkage {shrinkage:g}, Self", fixed_alone, fixed_alone)
        yield scored(f"shrinkage {shrinkage:g}, real + extra", fixed_mixed, fixed_mixed)
    extra_x = flatten_scaled(extra.x)
    yield {
        "subject": item.recording.subject, "recording": item.recording.id, "cell": "logs",
        "lw_real": lw_intensity(real, real_y), "lw_both": lw_intensity(*both(extra)),
        "variance_ratio": variance_ratio(extra_x, extra.y, real, real_y),
    }  # fmt: skip


def summary(rows: pd.DataFrame) -> dict[str, object]:
    """Per cell: the mean over subjects (each subject's recordings first) and the shift from
    Self over subjects; the logs' means."""
    cells = rows[rows["cell"] != "logs"]
    metrics = ["accuracy", "accuracy_pure"]
    by_subject = cells.groupby(["cell", "subject"], sort=False)[metrics].mean()
    out: dict[str, object] = {"cells": {}}
    self_ = by_subject.loc[SELF]
    for cell in dict.fromkeys(cells["cell"]):
        mine = by_subject.loc[cell]
        entry = {}
        for metric in metrics:
            estimate, low, high, level = hodges_lehmann((mine[metric] - self_[metric]).to_numpy())
            entry[metric] = round(float(mine[metric].mean()), 4)
            entry[f"{metric}_shift"] = [round(v, 4) for v in (estimate, low, high, level)]
        out["cells"][cell] = entry
    logs = rows[rows["cell"] == "logs"].groupby("subject")[["lw_real", "lw_both", "variance_ratio"]]
    out |= {k: round(float(v), 4) for k, v in logs.mean().mean().items()}
    out["n_subjects"] = int(cells["subject"].nunique())
    out["n_recordings"] = int(cells["recording"].nunique())
    return out


def markdown(lines: list[dict[str, object]]) -> str:
    """One table: a row per cell, a column pair per source (accuracy, shift from Self)."""
    sources = [line["source"] for line in lines]
    header = "| cell | " + " | ".join(f"{s}: acc. / shift [95 % CI]" for s in sources) + " |"
    rows = [header, "|---" * (len(sources) + 1) + "|"]
    for cell in lines[0]["cells"]:
        parts = []
        for line in lines:
            entry = line["cells"][cell]
            estimate, low, high, _ = entry["accuracy_shift"]
            parts.append(
                f"{100 * entry['accuracy']:.1f} / {100 * estimate:+.1f}"
                f" [{100 * low:+.1f}, {100 * high:+.1f}]"
            )
        rows.append(f"| {cell} | " + " | ".join(parts) + " |")
    for key in ("lw_real", "lw_both", "variance_ratio"):
        rows.append(f"| {key} | " + " | ".join(f"{line[key]:.3f}" for line in lines) + " |")
    return "\n".join(rows)


def main(argv: list[str] | None = None) -> list[dict[str, object]]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--experiment", default="oracle")
    parser.add_argument("--scenario", default="condition")
    add_store_arguments(parser)
    parser.add_argument("--markdown", action="store_true")
    args = parser.parse_args(argv)
    overrides = [f"experiment={args.experiment}", f"scenario={args.scenario}", "+cell=self"]
    cfg = compose_job([*overrides, f"scenario.query={QueryMode.ORACLE_SPLIT}"])
    spec = cell_spec(cfg, SelfMethod)  # the run's own: windows, prompts, seeds, count
    stored = stored_from(parser, args, spec, args.scenario)
    data = job_data(cfg)
    items = list(
        scored_recordings(data.recordings, make_folds(data.recordings, data.scenario), spec)
    )
    sources = ("chatemg", "persistence", "oracle") if stored else ("persistence", "oracle")
    lines = []
    for source in sources:
        rows = pd.DataFrame(
            row for item in items for row in recording_cells(item, spec, source, stored)
        )
        line = {
            "source": source, "experiment": args.experiment, "scenario": args.scenario,
            "dataset": data.dataset, "n_synthetic": spec.n_synthetic, "git_sha": git_sha(),
            "machine": machine(),
        } | summary(rows)  # fmt: skip
        lines.append(line)
        print(json.dumps(line), flush=True)
    if args.markdown:
        print(markdown(lines))
    return lines


if __name__ == "__main__":
    main()
