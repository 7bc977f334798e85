"""The statistics of a dose-response: how downstream gain moves with generator quality.

The points (:class:`DosePoint`: a snapshot level, one model, or an anchor, each with its skill
and its gain per subject over Self (balanced)) are :mod:`chatemg.report.dose`'s; what is
fitted over them is here:

- per classifier, over the levels of every family (one axis for all; anchors stand beside
  them, outside every fit), and over each family's own where a sweep has two or more: a
  **trend** over subjects (each subject's Spearman correlation of gain with quality, then a
  two-sided signed-rank test of those correlations), a **mixed model**
  ``gain ~ quality + (1 | subject)`` (statsmodels, REML) with a subject-cluster bootstrap
  interval of its slope, and the quality **q\\*** where the fitted gain crosses zero, with the
  same bootstrap's interval, reported only inside the measured range of the levels' skills;
  otherwise "not identifiable" and why: no trend, or the estimate and how far outside the
  measured range it lies;
- where a sweep holds two families or more, their **offset** at equal skill:
  ``gain ~ quality + family + (1 | subject)`` with the same bootstrap (:class:`FamilyOffset`).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy.stats import spearmanr

from chatemg import stats
from chatemg.report.display import NEUTRAL_COLOUR
from chatemg.stats import STATS_SEED

#: Subject-cluster bootstrap resamples of the mixed model.
RESAMPLES = 300
#: The fewest levels a trend or a model is fitted over.
MIN_LEVELS = 3


@dataclass(frozen=True)
class DosePoint:
    """A level (one snapshot step, its seeds averaged), one model (a step and a seed), or an
    anchor; its quality and, per classifier, its gain per subject over Self (balanced)."""

    name: str
    anchor: str | None  # the anchor's name; None for a trained generator's points
    generator: str | None  # the trained generator's config name (the family); None: anchors
    step: int | None
    seed: int | None  # None for a level (every seed) and the anchors
    seeds: int
    skill: float | None
    nll_gap: float | None
    gain: dict[str, dict[str, float]]  # classifier -> subject -> accuracy - Self (balanced)
    mean_gain: dict[str, float]
    run_ids: list[str]
    colour: str = NEUTRAL_COLOUR  # its generator's (or method's) display colour; not a number

    def numbers(self) -> dict[str, object]:
        """The report.json entry: every field but the colour."""
        return {k: v for k, v in vars(self).items() if k != "colour"}


@dataclass(frozen=True)
class DoseFit:
    """One classifier's dose-response over the levels of every family (``family`` None) or
    of one family (its generator's config name)."""

    classifier: str
    family: str | None
    n_subjects: int
    n_levels: int
    trend: dict[str, float | None]  # median rho over subjects, its signed-rank p (two-sided)
    mixed_model: dict[str, float | None]  # slope, its interval, intercept
    zero_crossing: dict[str, object]  # value and interval, or None with the reason

    @property
    def key(self) -> str:
        """Its report.json key: the classifier, then the family where the fit is one's."""
        return self.classifier if self.family is None else f"{self.classifier}/{self.family}"


def _classifiers_and_families(levels: list[DosePoint]) -> tuple[list[str], list[str | None]]:
    """The classifiers and the families of the levels, in their order."""
    classifiers = list(dict.fromkeys(c for p in levels for c in p.gain))
    return classifiers, list(dict.fromkeys(p.generator for p in levels))


def _interval(draws: np.ndarray, column: int) -> tuple[float, float]:
    """The 95 % percentile interval of one term's bootstrap draws (NaN without draws)."""
    if not len(draws):
        return (np.nan, np.nan)
    low, high = np.percentile(draws[:, column], [2.5, 97.5])
    return (float(low), float(high))


def dose_fits(levels: list[DosePoint]) -> list[DoseFit]:
    """Per classifier: trend, mixed model and zero crossing over every family's levels, then,
    where there are two families or more, over each family's own."""
    classifiers, families = _classifiers_and_families(levels)
    fits = [_fit(levels, c, None) for c in classifiers]
    if len(families) > 1:
        fits += [_fit([p for p in levels if p.generator == f], c, f)
                 for f in families for c in classifiers]  # fmt: skip
    return fits


def _frame(levels: list[DosePoint], classifier: str) -> pd.DataFrame:
    """One row per (subject, level): its quality and gain."""
    return pd.DataFrame(
        {"subject": s, "family": p.generator, "quality": p.skill, "gain": g}
        for p in levels
        if p.skill is not None
        for s, g in p.gain.get(classifier, {}).items()
    )


#: The mixed model's fixed effects: the line, and the line with a shift per family.
LINE = ("Intercept", "quality")


def _mixed(frame: pd.DataFrame, terms: tuple[str, ...] = LINE) -> tuple[float, ...] | None:
    """The fixed effects ``terms`` of gain ~ ``terms`` + (1 | subject) by REML (intercept,
    slope, then any 0/1 columns of ``frame`` named in ``terms``), None where it fails."""
    from statsmodels.formula.api import mixedlm  # heavy: only where a dose-response is read

    formula = "gain ~ " + " + ".join(terms[1:])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # convergence chatter on near-singular resamples
        try:
            fit = mixedlm(formula, frame, groups=frame["subject"]).fit(reml=True)
        except (ValueError, np.linalg.LinAlgError):
            return None
    values = tuple(float(fit.params[t]) for t in terms)
    return values if np.isfinite(values).all() else None


def _fit(levels: list[DosePoint], classifier: str, family: str | None) -> DoseFit:
    frame = _frame(levels, classifier)
    subjects = sorted(frame["subject"].unique()) if len(frame) else []
    n_levels = frame["quality"].nunique() if len(frame) else 0
    if n_levels < MIN_LEVELS or len(subjects) < 2:
        reason = f"{n_levels} quality levels and {len(subjects)} subjects: too few to fit"
        return DoseFit(classifier, family, len(subjects), n_levels, {}, {},
                       {"value": None, "reason": reason})  # fmt: skip
    trend = _trend(frame)
    fitted = _mixed(frame)
    if fitted is None:
        reason = "the mixed model did not fit"
        return DoseFit(classifier, family, len(subjects), n_levels, trend, {},
                       {"value": None, "reason": reason})  # fmt: skip
    intercept, slope = fitted
    draws = _bootstrap(frame, subjects)
    low, high = _interval(draws, 1)
    mixed = {"intercept": intercept, "slope": slope, "slope_ci_low": low,
             "slope_ci_high": high, "resamples": len(draws)}  # fmt: skip
    return DoseFit(
        classifier, family, len(subjects), n_levels, trend, mixed,
        _crossing(intercept, slope, draws, frame["quality"], low, high),
    )  # fmt: skip


def _trend(frame: pd.DataFrame) -> dict[str, float | None]:
    """Each subject's Spearman correlation of gain with quality, their median, and the
    two-sided signed-rank p that they centre on 0 (None where no subject's gain varies)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a constant gain has no rank correlation: NaN
        rhos = np.array(
            [spearmanr(g["quality"], g["gain"]).statistic for _, g in frame.groupby("subject")]
        )
    rhos = rhos[np.isfinite(rhos)]
    if rhos.size == 0:
        return {"median_rho": None, "p_two_sided": None, "n_subjects": 0}
    greater = stats.signed_rank_greater(rhos, STATS_SEED)
    less = stats.signed_rank_greater(-rhos, STATS_SEED)
    return {
        "median_rho": float(np.median(rhos)),
        "p_two_sided": stats.two_sided(greater, less),
        "n_subjects": int(rhos.size),
    }


def _bootstrap(
    frame: pd.DataFrame, subjects: list[str], terms: tuple[str, ...] = LINE
) -> np.ndarray:
    """The mixed model's ``terms`` on subject-cluster resamples (a drawn subject twice is two
    subjects), seeded; failed fits left out."""
    rng = np.random.default_rng(STATS_SEED)
    by_subject = {s: g for s, g in frame.groupby("subject")}
    draws = []
    for _ in range(RESAMPLES):
        picked = rng.choice(subjects, size=len(subjects), replace=True)
        resample = pd.concat(
            [by_subject[s].assign(subject=f"{s}#{i}") for i, s in enumerate(picked)]
        )
        fitted = _mixed(resample, terms)
        if fitted is not None:
            draws.append(fitted)
    return np.array(draws).reshape(-1, len(terms))


def _crossing(
    intercept: float, slope: float, draws: np.ndarray, quality: pd.Series, low: float, high: float
) -> dict[str, object]:
    """q* where the fitted gain is 0, with the bootstrap's interval, where it lies inside the
    measured skills; else None with the estimate, how far outside them it lies and why."""
    if not low > 0 and not high < 0:
        return {"value": None, "reason": "no trend: the slope's 95 % interval includes 0"}
    value = -intercept / slope
    lowest, highest = float(quality.min()), float(quality.max())
    if not lowest <= value <= highest:
        distance = value - highest if value > highest else lowest - value
        side = "above the highest" if value > highest else "below the lowest"
        edge = highest if value > highest else lowest
        reason = (f"the fitted crossing q* = {value:.2f} lies {distance:.2f} {side} measured"
                  f" skill ({edge:.2f})")  # fmt: skip
        return {"value": None, "estimate": value, "distance": distance, "reason": reason}
    crossings = -draws[:, 0] / draws[:, 1]
    ci = np.percentile(crossings[np.isfinite(crossings)], [2.5, 97.5])
    return {"value": value, "ci_low": float(ci[0]), "ci_high": float(ci[1])}


@dataclass(frozen=True)
class FamilyOffset:
    """At equal skill, how far one family's gain lies from the first family's: the shift of
    ``gain ~ quality + family + (1 | subject)`` over both families' levels, with a
    subject-cluster bootstrap interval. An axis on which gain depends on skill alone puts it
    at 0; an interval that excludes 0 says the families differ where their skill does not."""

    classifier: str
    family: str
    reference: str
    offset: float
    ci_low: float
    ci_high: float
    resamples: int


def family_offsets(levels: list[DosePoint]) -> list[FamilyOffset]:
    """Per classifier, each family's offset from the first family's (none with one family,
    or where the model does not fit)."""
    classifiers, families = _classifiers_and_families(levels)
    if len(families) < 2:
        return []
    out = []
    for classifier in classifiers:
        frame = _frame(levels, classifier)
        columns = [f"family_{i}" for i in range(1, len(families))]
        for column, family in zip(columns, families[1:], strict=True):
            frame[column] = (frame["family"] == family).astype(float)
        terms = (*LINE, *columns)
        fitted = _mixed(frame, terms)
        if fitted is None:
            continue
        draws = _bootstrap(frame, sorted(frame["subject"].unique()), terms)
        for index, family in enumerate(families[1:], start=len(LINE)):
            out.append(FamilyOffset(classifier, str(family), str(families[0]), fitted[index],
                                    *_interval(draws, index), len(draws)))  # fmt: skip
    return out
