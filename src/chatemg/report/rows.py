"""The rows of an accuracy table and the pairs of rows it compares.

A row is one cell of a sweep (classifier x method, a synthetic method's generator its own
row): its runs (one per seed) averaged per recording, then the subjects' means as in the
paper (:func:`chatemg.stats.summarize_subjects`). A table compares every synthetic row with
every other row of its classifier, each pair once (:func:`compare_rows`), and the primary
generators' comparisons with the baselines make its primary family
(:func:`chatemg.report.comparisons.primary_family`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import pandas as pd

from chatemg.report.comparisons import Comparison, PrimaryFamily, compare, primary_family
from chatemg.report.display import NEUTRAL_COLOUR, Display
from chatemg.report.sweep import mean_over_runs, seed_column
from chatemg.stats import summarize_subjects


@dataclass(frozen=True)
class AccuracyRow:
    """One classifier x method of one scenario: the runs of one cell (one per seed)."""

    classifier: str
    method: str
    generator: str
    synthetic: bool
    run_ids: tuple[str, ...]
    subject_mean: dict[str, float]
    subject_std: dict[str, float]  # recording level: std over the subject's recordings
    average: float
    subject_spread: float  # std (ddof 1) over subjects of their means; NaN for one subject
    seeds: int | None  # distinct generator seeds; None where the method trains no generator
    seed_spread: float | None  # std (ddof 1) over seeds of the cell's average, seeds > 1
    accuracies: pd.Series  # per recording (mean over seeds), indexed by subject + pairing_keys
    comparisons: dict[str, Comparison]  # synthetic method label -> it against this row
    balanced_average: float | None = None  # the same runs' average of the balanced twin
    primary: bool = False  # its generator's comparisons make the table's primary family
    order: tuple = ()  # its place within its classifier (Display.row_order)
    colour: str = NEUTRAL_COLOUR  # in every figure

    @property
    def run_id(self) -> str:
        return self.run_ids[0]


def compare_rows(
    cells: list[AccuracyRow], synthetic: tuple[str, ...], dataset: str, margin: float
) -> tuple[tuple[AccuracyRow, ...], PrimaryFamily]:
    """The rows with their comparisons - each ``synthetic`` row (by label) against every other
    row of its classifier that :func:`_compared_to` allows - the primary ones Holm-adjusted
    over their family where it can reject, and that family."""
    found = [
        (row, other, compare(other.accuracies, row.accuracies, dataset, margin))
        for row in cells
        for other in cells
        if other.classifier == row.classifier
        and other.method in synthetic
        and _compared_to(other, row)
    ]
    found = [(row, other, c) for row, other, c in found if c is not None]
    family, adjusted = primary_family([c for row, other, c in found if _is_primary(other, row)])
    members = iter(adjusted)
    comparisons: dict[int, dict[str, Comparison]] = {id(row): {} for row in cells}
    for row, other, c in found:
        comparisons[id(row)][other.method] = next(members) if _is_primary(other, row) else c
    return tuple(replace(row, comparisons=comparisons[id(row)]) for row in cells), family


def cell_row(
    runs: pd.DataFrame,
    scored: dict[str, pd.Series],
    balanced: dict[str, pd.Series],
    display: Display,
) -> AccuracyRow | None:
    """The row of one cell's runs (the same cell, one run per seed): per recording the mean
    over seeds, then the subjects' means as in the paper, and the same average of the
    ``balanced`` twin where the runs have it. None without results."""
    per_run = {r: scored[r] for r in runs["run_id"] if r in scored and len(scored[r])}
    if not per_run:
        return None
    first = runs.iloc[0]
    accuracies = mean_over_runs(per_run, per_run)
    summary = summarize_subjects(accuracies.rename("accuracy").reset_index())
    means = pd.Series(summary.mean)
    seeds = seed_column(runs[runs["run_id"].isin(per_run)])
    synthetic = display.adds_windows(first["method"])  # its windows are draws: seeds replicate
    twin = {r: balanced[r] for r in per_run if r in balanced and len(balanced[r])}
    twin_average = (
        summarize_subjects(mean_over_runs(twin, twin).rename("accuracy").reset_index()).average
        if twin
        else None
    )
    return AccuracyRow(
        classifier=first["classifier"],
        method=first["label"],
        generator=first["generator"],
        synthetic=synthetic,
        run_ids=tuple(per_run),
        subject_mean=summary.mean,
        subject_std=summary.std,
        average=summary.average,
        subject_spread=float(means.std(ddof=1)) if len(means) > 1 else float("nan"),
        seeds=seeds.nunique() if synthetic else None,
        seed_spread=_seed_spread(per_run, seeds) if synthetic and seeds.nunique() > 1 else None,
        accuracies=accuracies,
        comparisons={},
        balanced_average=twin_average,
        primary=display.primary(first["generator"]),
        order=display.row_order(first["method"], first["generator"]),
        colour=display.row_colour(first["method"], first["generator"]),
    )


def _seed_spread(per_run: dict[str, pd.Series], seeds: pd.Series) -> float:
    """Std (ddof 1) over seeds of the cell's average over subjects (each seed's runs pooled)."""
    averages = {}
    for seed in dict.fromkeys(seeds):
        runs = [per_run[r] for r in seeds.index[seeds == seed]]
        pooled = pd.concat(runs, axis=1).mean(axis=1).rename("accuracy").reset_index()
        averages[seed] = summarize_subjects(pooled).average
    return float(np.std(list(averages.values()), ddof=1))


def _is_primary(synthetic: AccuracyRow, baseline: AccuracyRow) -> bool:
    return synthetic.primary and not baseline.synthetic


def _compared_to(synthetic: AccuracyRow, other: AccuracyRow) -> bool:
    """Whether the table compares ``synthetic`` with ``other``: every baseline, and a
    generator only if it comes later (the primary generators first, then row order), so each
    pair is one row, this generator minus that one."""
    if not other.synthetic:
        return True
    return _pair_rank(synthetic) < _pair_rank(other)


def _pair_rank(row: AccuracyRow) -> tuple[int, tuple]:
    return (0 if row.primary else 1, row.order)
