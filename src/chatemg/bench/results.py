"""What a finished benchmark job logs to its run: metrics, the per-recording table, figures.

The metrics are the accuracies (per subject, averaged over subjects as the paper does, and
their balanced and single-intent twins), what a patient feels, the generators' quality per
intent, the discriminative scores and the synthetic method's controls; the per-recording table
is ``results/recordings.csv``, which reports recompute every number from; the figures are the
t-SNE, the sample panel and the generators' learning curves (:mod:`chatemg.bench.figures`).
"""

from __future__ import annotations

import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np

from chatemg.bench.cell import FELT, CellResult
from chatemg.bench.figures import learning_curves_figure, samples_figure, tsne_figure
from chatemg.bench.spec import CellSpec
from chatemg.stats import summarize_subjects
from chatemg.synthesis import Quality
from chatemg.tracking import CONTROLS, QUALITY_METRICS, JobRun


def quality_metrics(intent: str, values: list[Quality]) -> dict[str, float]:
    """``<metric>/<intent>``: each quality field's mean over the scored recordings."""
    out = {}
    for field_name, metric in QUALITY_METRICS.items():
        numbers = [getattr(q, field_name) for q in values]
        numbers = [v for v in numbers if v is not None and np.isfinite(v)]
        if numbers:
            out[f"{metric}/{intent}"] = float(np.mean(numbers))
    return out


def log_result(
    run: JobRun,
    result: CellResult,
    spec: CellSpec,
    name: str,
    embed: Callable[[np.ndarray], np.ndarray] | None = None,
) -> float:
    """Log a finished cell: its metrics, per-recording table and figures; its accuracy.

    ``embed`` computes the t-SNE figure's embeddings (default: afresh, see ``tsne_figure``).
    """
    table = result.recordings
    summary = summarize_subjects(table)
    metrics = {
        "accuracy": float(table["accuracy"].mean()),
        "accuracy_std": float(table["accuracy"].std(ddof=0)),
        "accuracy_subject_average": summary.average,
        "n_recordings": len(table),
        "generators_trained": result.generators_trained,
        "generators_reused": result.generators_reused,
    }
    metrics |= {f"accuracy/{subject}": value for subject, value in summary.mean.items()}
    for metric in ("balanced_accuracy", "accuracy_pure", "balanced_accuracy_pure", *FELT):
        if metric in table and table[metric].notna().any():  # over recordings that have it
            metrics[metric] = float(table[metric].mean())
    for intent, values in result.quality.items():
        metrics |= quality_metrics(intent, values)
    for intent, scores in result.discrimination.items():
        metrics |= {
            f"{name}/{intent}": value
            for name, value in scores.metrics().items()
            if np.isfinite(value)
        }
    for control in CONTROLS:  # averaged as accuracy_subject_average is: subjects first
        if control in table and table[control].notna().any():
            metrics[control] = float(table.groupby("subject")[control].mean().mean())
    run.log_metrics(metrics)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "recordings.csv"
        table.to_csv(path, index=False)
        run.log_artifact(path, "results")
    if "synthetic" in result.examples:
        rec_id, support, query, synthetic = result.examples["synthetic"]
        title = f"{name} - {rec_id}"
        run.log_figure(tsne_figure(synthetic, query, title, spec.seed, embed), "figures/tsne.png")
        run.log_figure(
            samples_figure(support, synthetic, spec.prompt_length, title), "figures/samples.png"
        )
    if result.curves:
        figure = learning_curves_figure(result.curves, f"{name}: generators' validation loss")
        run.log_figure(figure, "figures/learning_curves.png")
    return metrics["accuracy"]
