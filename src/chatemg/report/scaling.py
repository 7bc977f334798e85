"""The scaling section: downstream gain against generator quality, one point per trained model.

A scaling sweep (``experiment=scaling``) trains one generator per size, step budget and seed
and scores each downstream beside the balanced-Self control (no synthetic data, every intent
counted equally). Whether a better generator buys more accuracy is a dose-response question,
not a test of one cell, so this section answers it with a rank correlation over the models
and an interval, whatever its sign.

A run belongs to the sweep's scaling study when its overrides set ``scaling.size`` (the sweep
varies it, so :func:`chatemg.report.sweep.variants` keeps it); its steps and seed are the
params ``budget.generator_train.max_steps`` and ``seed`` every job logs. A model's quality
(NLL, energy) is the same in each of its classifiers' runs, which score one stored generator
on the same windows; its TSTR and gain differ by classifier.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.figure import Figure
from scipy.stats import rankdata

from chatemg.intents import INTENTS
from chatemg.report.document import Block, Heading, Image, Paragraph, Table
from chatemg.report.plots import save
from chatemg.report.sweep import Sweep
from chatemg.report.tables import (
    CLASSIFIER_LABELS,
    CLASSIFIER_ORDER,
    STATS_SEED,
    Cell,
    mean_over_runs,
    run_scores,
)
from chatemg.stats import pair_by_subject

SIZE_KEY = "scaling.size"
STEPS_PARAM = "params.budget.generator_train.max_steps"
SEED_PARAM = "params.seed"
CONTROL = "self_balanced"
#: The floors an NLL gap is taken to: the momentum floor where every intent logged it (a
#: predictor of the next change from the previous one, the bar a model that reads its context
#: must clear), else the one-step-change floor of runs from before it.
FLOORS = ("nll_floor_momentum", "nll_floor")
#: The fewest models a rank correlation is stated over (two points always rank perfectly).
MIN_MODELS = 3
RESAMPLES = 2000
INTERVAL_METHOD = (
    f"95 % percentile-bootstrap interval over models ({RESAMPLES} resamples, seed {STATS_SEED};"
    " it under-covers at a dozen points: a spread, not a test)"
)


@dataclass(frozen=True)
class ScalingPoint:
    """One trained model (size, steps, seed): its quality and what it buys downstream."""

    size: str
    steps: int
    seed: int
    nll_gap: float | None  # mean over intents of nll - floor (nats; below 0 = beats it)
    floor: str | None  # which floor of FLOORS the gap is taken to
    energy: float | None  # mean over intents of the energy score
    tstr: dict[str, float]  # classifier -> accuracy trained on synthetic windows alone
    gain: dict[str, float]  # classifier -> mean over subjects of accuracy - balanced Self
    run_ids: list[str]


@dataclass(frozen=True)
class RankCorrelation:
    """Spearman's rho between the models' NLL gap and one classifier's gain."""

    classifier: str
    n_models: int
    rho: float | None  # None where the gaps or the gains do not vary
    ci_low: float | None
    ci_high: float | None
    interval_method: str = INTERVAL_METHOD


def size_of(variant: str) -> str | None:
    """The ``scaling.size`` a run's variant sets (``"k=v, k=v"``), None where it sets none."""
    for part in variant.split(", "):
        key, _, value = part.partition("=")
        if key == SIZE_KEY:
            return value
    return None


def scaling_points(sweep: Sweep) -> list[ScalingPoint]:
    """One point per model of the sweep's synthetic runs with a size, by size, steps, seed."""
    runs = sweep.runs.assign(size=[size_of(v) for v in sweep.runs["variant"]])
    models = runs[runs["size"].notna() & (runs["method"] == "synthetic")]
    if models.empty:
        return []
    accuracies = run_scores(sweep.recordings, "accuracy")
    controls = _controls(runs, accuracies)
    points = [
        _point(group, accuracies, controls)
        for _, group in models.groupby(["variant", SEED_PARAM], sort=False)
    ]
    return sorted(points, key=lambda p: (p.size, p.steps, p.seed))


def _controls(runs: pd.DataFrame, accuracies: dict[str, pd.Series]) -> dict[tuple, pd.Series]:
    """(classifier, seed) -> the balanced-Self accuracy per recording, averaged over that
    control's runs (a product sweep repeats it under every size and budget)."""
    found = runs[runs["method"] == CONTROL]
    return {
        key: mean_over_runs(accuracies, group["run_id"])
        for key, group in found.groupby(["classifier", SEED_PARAM])
    }


def _point(
    model: pd.DataFrame, accuracies: dict[str, pd.Series], controls: dict[tuple, pd.Series]
) -> ScalingPoint:
    """The model's point from its runs (one per classifier)."""
    first = model.iloc[0]
    seed = first[SEED_PARAM]
    gain = {}
    for classifier, runs in model.groupby("classifier"):
        control = controls.get((classifier, seed))
        if control is not None:
            pairs = pair_by_subject(mean_over_runs(accuracies, runs["run_id"]), control)
            if pairs.subjects:
                gain[str(classifier)] = float(np.mean(pairs.synthetic - pairs.baseline))
    nll_gap, floor = _nll_gap(model)
    energy = _per_intent(model, "energy")
    return ScalingPoint(
        size=str(first["size"]),
        steps=int(first[STEPS_PARAM]),
        seed=int(seed),
        nll_gap=nll_gap,
        floor=floor,
        energy=float(np.mean(list(energy.values()))) if energy else None,
        tstr=_tstr(model),
        gain=gain,
        run_ids=list(model["run_id"]),
    )


def _tstr(model: pd.DataFrame) -> dict[str, float]:
    """``{classifier: TSTR accuracy}`` of the model's runs that logged it."""
    if "metrics.tstr" not in model:
        return {}
    logged = model.dropna(subset=["metrics.tstr"]).groupby("classifier")["metrics.tstr"].mean()
    return {str(c): float(v) for c, v in logged.items()}


def _per_intent(runs: pd.DataFrame, metric: str) -> dict[str, float]:
    """``{intent: mean over the runs}`` of ``metrics.<metric>/<intent>``, where logged."""
    means = {}
    for intent in INTENTS:
        column = f"metrics.{metric}/{intent.label}"
        if column in runs and runs[column].notna().any():
            means[intent.label] = float(runs[column].mean())
    return means


def _nll_gap(runs: pd.DataFrame) -> tuple[float | None, str | None]:
    """Mean over intents of nll - floor, and the floor's name (the first of FLOORS logged for
    every intent with an NLL); (None, None) where the runs logged no NLL or no floor."""
    nll = _per_intent(runs, "nll")
    for name in FLOORS:
        floor = _per_intent(runs, name)
        if nll and set(nll) <= set(floor):
            return float(np.mean([nll[i] - floor[i] for i in nll])), name
    return None, None


def rank_correlations(points: list[ScalingPoint]) -> list[RankCorrelation]:
    """Per classifier, Spearman's rho between NLL gap and gain over the models that have both,
    with its percentile-bootstrap interval (resampling models); none under MIN_MODELS."""
    if len(points) < MIN_MODELS:
        return []
    classifiers = sorted({c for p in points for c in p.gain}, key=_classifier_order)
    found = []
    for classifier in classifiers:
        scored = [p for p in points if p.nll_gap is not None and classifier in p.gain]
        x = np.array([p.nll_gap for p in scored])
        y = np.array([p.gain[classifier] for p in scored])
        found.append(RankCorrelation(classifier, len(x), *_with_interval(x, y)))
    return found


def _with_interval(x: np.ndarray, y: np.ndarray) -> tuple[float | None, ...]:
    """rho and its percentile-bootstrap interval; all None under MIN_MODELS pairs, and an
    interval None where every resample is constant."""
    if len(x) < MIN_MODELS:
        return None, None, None
    rho = _spearman(x[None], y[None])[0]
    drawn = np.random.default_rng(STATS_SEED).integers(0, len(x), size=(RESAMPLES, len(x)))
    spread = _spearman(x[drawn], y[drawn])
    spread = spread[np.isfinite(spread)]
    low, high = np.percentile(spread, [2.5, 97.5]) if spread.size else (np.nan, np.nan)
    return _finite(rho), _finite(low), _finite(high)


def _spearman(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Spearman's rho of each row pair (average ranks for ties); NaN where a row is constant."""
    rx, ry = rankdata(x, axis=1), rankdata(y, axis=1)
    rx, ry = rx - rx.mean(axis=1, keepdims=True), ry - ry.mean(axis=1, keepdims=True)
    scale = np.sqrt((rx**2).sum(axis=1) * (ry**2).sum(axis=1))
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(scale > 0, (rx * ry).sum(axis=1) / scale, np.nan)


def _finite(value: float) -> float | None:
    return float(value) if np.isfinite(value) else None


def _classifier_order(classifier: str) -> tuple[int, str]:
    """Tables' classifier order (:data:`CLASSIFIER_ORDER`), unknown ones last by name."""
    known = classifier in CLASSIFIER_ORDER
    return (CLASSIFIER_ORDER.index(classifier) if known else len(CLASSIFIER_ORDER), classifier)


def relationship(points: list[ScalingPoint], correlations: list[RankCorrelation]) -> str:
    """The one sentence that states the measured relationship, or why none is stated."""
    if len(points) < MIN_MODELS:
        return (
            f"No relationship is stated: {len(points)} trained model(s), and a rank"
            f" correlation needs at least {MIN_MODELS}."
        )
    parts = [
        f"{CLASSIFIER_LABELS.get(c.classifier, c.classifier)} ρ = {_signed(c.rho)}"
        f" [{_signed(c.ci_low)}, {_signed(c.ci_high)}] over {c.n_models} models"
        for c in correlations
    ]
    return (
        "Spearman rank correlation between a model's NLL gap to its floor and its gain over"
        f" Self (balanced), with its {INTERVAL_METHOD}:"
        f" {'; '.join(parts) or 'no classifier has a control'}; a negative ρ means that the"
        " models closer to their floor gain more."
    )


def _signed(value: float | None) -> str:
    return "–" if value is None else f"{value:+.2f}"


def scaling_grid(points: list[ScalingPoint]) -> tuple[list[str], list[list[Cell]]]:
    """One row per model: size, steps, seed, NLL gap, energy, and per classifier TSTR and
    the gain over balanced Self (percentage points)."""
    classifiers = sorted({c for p in points for c in (*p.gain, *p.tstr)}, key=_classifier_order)
    header = ["Size", "Steps", "Seed", "NLL gap", "Energy"]
    for classifier in classifiers:
        label = CLASSIFIER_LABELS.get(classifier, classifier)
        header += [f"{label} TSTR (%)", f"{label} gain (pp)"]
    body = []
    for p in points:
        row = [Cell(p.size), Cell(str(p.steps)), Cell(str(p.seed))]
        row += [Cell(_number(p.nll_gap, "+.3f")), Cell(_number(p.energy, ".3f"))]
        for classifier in classifiers:
            tstr, gain = p.tstr.get(classifier), p.gain.get(classifier)
            row.append(Cell(_number(None if tstr is None else 100 * tstr, ".1f")))
            row.append(Cell(_number(None if gain is None else 100 * gain, "+.1f")))
        body.append(row)
    return header, body


def _number(value: float | None, spec: str) -> str:
    return "–" if value is None else format(value, spec)


MARKERS = "osD^v<>p*h"


def scaling_figure(points: list[ScalingPoint]) -> Figure:
    """Gain over balanced Self (y, pp) against NLL gap (x): one marker per model and
    classifier, its shape the size, its colour the classifier, its label the steps."""
    figure = Figure(figsize=(7.0, 4.8))
    ax = figure.subplots()
    sizes = list(dict.fromkeys(p.size for p in points))
    classifiers = sorted({c for p in points for c in p.gain}, key=_classifier_order)
    for i, classifier in enumerate(classifiers):
        for j, size in enumerate(sizes):
            mine = [p for p in points if p.size == size and p.nll_gap is not None]
            mine = [p for p in mine if classifier in p.gain]
            if not mine:
                continue
            xs, ys = [p.nll_gap for p in mine], [100 * p.gain[classifier] for p in mine]
            label = f"{CLASSIFIER_LABELS.get(classifier, classifier)}, size {size}"
            marker = MARKERS[j % len(MARKERS)]
            ax.scatter(xs, ys, marker=marker, color=f"C{i}", alpha=0.75, label=label)
            for p, x, y in zip(mine, xs, ys, strict=True):
                ax.annotate(str(p.steps), (x, y), xytext=(3, 3), textcoords="offset points",
                            fontsize=6)  # fmt: skip
    ax.axhline(0, color="gray", linewidth=1)
    ax.axvline(0, color="gray", linewidth=1, linestyle=":")
    ax.set_xlabel("NLL gap to the floor (nats per value, mean over intents; < 0 beats it)")
    ax.set_ylabel("accuracy - Self (balanced) (pp, mean over subjects)")
    ax.set_title("Downstream gain against generator quality (labels: training steps)", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    figure.tight_layout()
    return figure


CAPTION = (
    "One row per trained model (size, training steps, seed). NLL gap = mean over intents of"
    " the held-out teacher-forced NLL minus its floor (report.json: which floor, `floor`; the"
    " momentum floor where logged); Energy = mean over intents of the energy score; TSTR ="
    " query accuracy of the classifier trained on synthetic windows alone; gain = query"
    " accuracy with the synthetic windows minus Self (balanced) with the same classifier and"
    " seed, each subject's recordings averaged, then the mean over subjects (percentage"
    " points)."
)


def scaling_section(
    points: list[ScalingPoint], correlations: list[RankCorrelation], folder: Path
) -> list[Block]:
    """The section: the sentence, the models' table and the figure (the sentence alone, a
    refusal, under MIN_MODELS models); nothing for a sweep that is no scaling study."""
    if not points:
        return []
    blocks: list[Block] = [Heading("Dose-response: downstream gain against generator quality")]
    blocks.append(Paragraph(relationship(points, correlations)))
    if len(points) < MIN_MODELS:
        return blocks
    header, body = scaling_grid(points)
    png = save(scaling_figure(points), folder / "figures", "scaling")
    alt = "Gain over balanced Self against the NLL gap, one marker per model and classifier"
    return [*blocks, Table(header, body, CAPTION), Image(png.relative_to(folder), alt)]
