"""The dose-response section: downstream gain against generator quality (experiment=scaling).

A scaling sweep keeps, per generator family, one training run per seed at several steps
(``budget.generator_snapshot`` on each job: 0, the untrained network, up to the longest run)
and scores every snapshot downstream beside Self (balanced), with the anchors - the sweep's
other generators (random walk, persistence, nearest) and the oracle's held-out real windows -
on the same axis. Whether a better generator buys accuracy, and how good it must be to stop
losing, is read here:

- **quality**, a score every point has: the energy-score skill calibrated by the real-vs-real
  reference, ``(E_persistence - E) / (E_persistence - E_real)`` per intent, averaged over
  intents. 0 is persistence; 1 is what real continuations of the same context score on the
  same prompts (``energy_real``, :func:`chatemg.generators.scoring.scores.energy_score_real`),
  so real windows stand at 1 by measurement, not by definition: a skill against 0
  (``1 - E / E_persistence``) never reaches 1, since a perfect sampler's expected energy score
  is half the distance between two real draws. The reference bounds that score from above (its
  windows share the prompt's context, not its state), so a generator that reads the prompt can
  stand above 1. The oracle, whose windows are real windows of the same context, stands at 1.
  An intent whose reference does not beat persistence has no axis and is left out; a run
  without the reference has no skill. The NLL gap to the momentum floor where the point has a
  likelihood;
- **gain** per subject: its accuracy (a subject's recordings averaged, a level's seeds
  averaged before that: generator seeds are replicates, never matched to a seed of Self) minus
  Self (balanced) with the same classifier;
- per classifier, the fits of :mod:`chatemg.report.dose_fit` over the levels (trend, mixed
  model, zero crossing, the families' offset at equal skill);
- each level and anchor against Self (balanced) with the verdict rules of the ablation points
  (:mod:`chatemg.report.ablation`), which report.json's ``summary`` carries.
"""

from __future__ import annotations

from functools import partial
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from chatemg import stats
from chatemg.intents import INTENTS
from chatemg.report import dose_fit
from chatemg.report.ablation import compare_with_self, holm_verdicts
from chatemg.report.display import NEUTRAL_COLOUR, Display
from chatemg.report.document import Block, Cell, Image, Paragraph, Table
from chatemg.report.dose_fit import DoseFit, DosePoint, FamilyOffset
from chatemg.report.plots import save
from chatemg.report.sweep import Sweep, mean_over_runs, run_scores
from chatemg.tracking import NO_GENERATOR

SNAPSHOT = "params.budget.generator_snapshot"


def _skill(runs: pd.DataFrame) -> float | None:
    """Energy-score skill between persistence (0) and the real-vs-real reference (1), mean
    over the intents the runs scored with a reference that beats persistence."""
    skills = []
    for intent in INTENTS:
        columns = [f"metrics.{m}/{intent.label}" for m in ("energy", "energy_persistence",
                                                           "energy_real")]  # fmt: skip
        if not all(c in runs and runs[c].notna().any() for c in columns):
            continue
        energy, persistence, real = (runs[c].mean() for c in columns)
        if persistence > real:
            skills.append((persistence - energy) / (persistence - real))
    return float(np.mean(skills)) if skills else None


def _nll_gap(runs: pd.DataFrame) -> float | None:
    """Mean over intents of the NLL minus the momentum floor (None without an NLL)."""
    gaps = []
    for intent in INTENTS:
        nll, floor = (f"metrics.{m}/{intent.label}" for m in ("nll", "nll_floor_momentum"))
        if nll in runs and floor in runs and runs[nll].notna().any():
            gaps.append(runs[nll].mean() - runs[floor].mean())
    return float(np.mean(gaps)) if gaps else None


def _gains(
    runs: pd.DataFrame, scores: dict[str, pd.Series], controls: dict[str, pd.Series]
) -> dict[str, dict[str, float]]:
    """Per classifier, per subject: the runs' accuracy (seeds averaged per recording) minus
    the control's."""
    out = {}
    for classifier, mine in runs.groupby("classifier"):
        control = controls.get(str(classifier))
        ids = [r for r in mine["run_id"] if r in scores]
        if control is None or not ids:
            continue
        pairs = stats.pair_by_subject(mean_over_runs(scores, ids), control)
        gains = pairs.synthetic - pairs.baseline
        out[str(classifier)] = dict(zip(pairs.subjects, gains, strict=True))
    return out


def _point(
    name: str,
    anchor: str | None,
    generator: str | None,
    step: int | None,
    seed: int | None,
    runs: pd.DataFrame,
    scores: dict[str, pd.Series],
    controls: dict[str, pd.Series],
    skill: float | None = None,
    colour: str = NEUTRAL_COLOUR,
) -> DosePoint:
    """The point of ``runs``: their quality (``skill`` where it is known, the oracle's) and
    their gain over the controls, drawn in ``colour``."""
    gain = _gains(runs, scores, controls)
    seeds = int(runs["params.seed"].nunique()) if "params.seed" in runs else 1
    return DosePoint(
        name, anchor, generator, step, seed, seeds, _skill(runs) if skill is None else skill,
        _nll_gap(runs), gain, {c: float(np.mean(list(g.values()))) for c, g in gain.items()},
        list(runs["run_id"]), colour,
    )  # fmt: skip


def dose_points(sweep: Sweep) -> tuple[list[DosePoint], list[DosePoint], list[DosePoint]]:
    """The sweep's levels, models and anchors (all empty for a sweep without snapshots).

    A trained generator is one whose runs carry a snapshot step; the levels and models are
    each family's (in display order), the anchors every other generator and the oracle.
    """
    runs, display = sweep.runs, sweep.display
    if SNAPSHOT not in runs:
        return [], [], []
    steps = pd.to_numeric(runs[SNAPSHOT], errors="coerce")
    trained = steps.notna() & (runs["generator"] != NO_GENERATOR)
    models = runs[trained].assign(step=steps[trained].astype(int))
    if models.empty:
        return [], [], []
    scores = run_scores(sweep.recordings, "accuracy")
    controls = {
        str(c): mean_over_runs(scores, [r for r in g["run_id"] if r in scores])
        for c, g in runs[runs["method"] == display.control].groupby("classifier")
    }
    families = sorted(set(models["generator"]), key=lambda g: (display.order("generator", g), g))
    levels, each = [], []
    for family in families:
        label, colour = display.label("generator", family), display.colour("generator", family)
        for step, level in models[models["generator"] == family].groupby("step", sort=True):
            name = f"{label} step {step}"
            levels.append(_point(name, None, family, int(step), None, level, scores, controls,
                                 colour=colour))  # fmt: skip
            for seed, model in level.groupby("params.seed", sort=True):
                each.append(_point(f"{name} seed {seed}", None, family, int(step), int(seed),
                                   model, scores, controls, colour=colour))  # fmt: skip
    anchors = []  # the other generators, in display order, then the oracle
    others = runs[~trained & (runs["generator"] != NO_GENERATOR)]
    ordered = sorted(set(others["generator"]), key=lambda g: (display.order("generator", g), g))
    for generator in ordered:
        name = display.label("generator", generator)
        mine = others[others["generator"] == generator]
        anchors.append(_point(name, name, None, None, None, mine, scores, controls,
                              colour=display.colour("generator", generator)))  # fmt: skip
    oracle = runs[runs["method"] == display.bound]
    if not oracle.empty:  # its windows are the reference's: real ones of the same context
        name = display.label("method", display.bound)
        anchors.append(_point(name, name, None, None, None, oracle, scores, controls, skill=1.0,
                              colour=display.colour("method", display.bound)))  # fmt: skip
    return levels, each, anchors


def dose_summary(
    levels: list[DosePoint], anchors: list[DosePoint], margin: float
) -> list[dict[str, object]]:
    """Each level and anchor against Self (balanced), per classifier, the subject the unit,
    with the ablation points' verdict rules (Holm over them where they can reject)."""
    rows = []
    for point in [*levels, *anchors]:
        for classifier, gain in point.gain.items():
            g = np.array(list(gain.values()))
            compared = compare_with_self(g, np.zeros_like(g), margin)
            rows.append({"name": point.name, "anchor": point.anchor, "step": point.step,
                         "classifier": classifier, "skill": point.skill} | compared)  # fmt: skip
    holm_verdicts(rows)
    return rows


def _signed(value: float | None, scale: float = 100.0, spec: str = "+.1f") -> str:
    return "–" if value is None or not np.isfinite(value) else format(scale * value, spec)


def dose_grid(
    rows: list[dict[str, object]], display: Display
) -> tuple[list[str], list[list[Cell]]]:
    """One line per point and classifier: quality, gain over Self (balanced) and verdict."""
    shift = f"Δ vs {display.control_short} [95 % CI]"
    header = ["Point", "Classifier", "Skill", "Subjects", shift, "Verdict"]
    body = [
        [
            Cell(str(r["name"])), Cell(display.classifier(str(r["classifier"]))),
            Cell(_signed(r["skill"], 1.0, ".3f")), Cell(str(r["n_subjects"])),
            Cell(f"{_signed(r['estimate'])} [{_signed(r['ci_low'])}, {_signed(r['ci_high'])}]"),
            Cell(str(r["verdict"]), bold=True),
        ]
        for r in rows
    ]  # fmt: skip
    return header, body


def _fit_phrase(fit: DoseFit, display: Display) -> str:
    """One fit in words: its slope, trend and zero crossing."""
    label = display.classifier(fit.classifier)
    if fit.family is not None:
        label = f"{display.label('generator', fit.family)}, {label}"
    if not fit.mixed_model:
        return f"{label}: {fit.zero_crossing.get('reason', 'no fit')}"
    m, z, t = fit.mixed_model, fit.zero_crossing, fit.trend
    slope = (f"slope {_signed(m['slope'])} points per unit of skill"
             f" [{_signed(m['slope_ci_low'])}, {_signed(m['slope_ci_high'])}]")  # fmt: skip
    crossing = (
        f"q* = {z['value']:.2f} [{z['ci_low']:.2f}, {z['ci_high']:.2f}]"
        if z.get("value") is not None
        else f"q* not identifiable ({z['reason']})"
    )
    trend = (
        f"per-subject trend median ρ {t['median_rho']:+.2f} (p {t['p_two_sided']:.2g})"
        if t.get("median_rho") is not None
        else "no subject's gain varies with quality"
    )
    return f"{label}: {slope}, {trend}, {crossing}"


def dose_sentence(fits: list[DoseFit], offsets: list[FamilyOffset], display: Display) -> str:
    """The measured relationship per classifier over every family's levels, in one sentence;
    then, where there are two families or more, each family's own in a second, and how far
    apart they lie at equal skill in a third."""
    pooled = [f for f in fits if f.family is None]
    own = [f for f in fits if f.family is not None]
    over = "every family's snapshots" if own else "the trained generator's snapshots"
    text = (
        f"Dose-response over {over} (gain ~ skill + (1 | subject), subject-cluster bootstrap"
        f" of {dose_fit.RESAMPLES}): " + "; ".join(_fit_phrase(f, display) for f in pooled) + "."
    )
    if own:
        text += " Each family alone: " + "; ".join(_fit_phrase(f, display) for f in own) + "."
    if offsets:
        label = partial(display.label, "generator")
        parts = [
            f"{label(o.family)} - {label(o.reference)}, {display.classifier(o.classifier)}:"
            f" {_signed(o.offset)} points [{_signed(o.ci_low)}, {_signed(o.ci_high)}]"
            for o in offsets
        ]
        text += (" At equal skill (gain ~ skill + family + (1 | subject), the same bootstrap): "
                 + "; ".join(parts) + ".")  # fmt: skip
    return text


def dose_figure(levels, each, anchors, fits, display: Display) -> Figure:
    """Gain over Self (balanced) against skill, one panel per classifier: the models (one
    line per family and seed through its steps), the levels' means, the anchors, the line
    fitted over every family (solid) and each family's own (dashed, its colour)."""
    pooled = [f for f in fits if f.family is None]
    figure = Figure(figsize=(5.0 * max(1, len(pooled)), 4.4))
    axes = figure.subplots(1, max(1, len(pooled)), squeeze=False).ravel()
    for ax, fit in zip(axes, pooled, strict=False):
        c = fit.classifier
        lines: dict[tuple[str, int], list[DosePoint]] = {}  # a model's generator and seed
        for p in sorted(each, key=lambda p: p.step or 0):
            if c in p.mean_gain and p.skill is not None:
                lines.setdefault((str(p.generator), int(p.seed or 0)), []).append(p)
        for _, mine in sorted(lines.items()):  # the colour is the trained generator's
            ax.plot([p.skill for p in mine], [100 * p.mean_gain[c] for p in mine], "o-",
                    color=mine[0].colour, alpha=0.35, linewidth=1)  # fmt: skip
        for p in levels:
            if c in p.mean_gain and p.skill is not None:
                ax.scatter(p.skill, 100 * p.mean_gain[c], color=p.colour, s=40, zorder=3)
                ax.annotate(str(p.step), (p.skill, 100 * p.mean_gain[c]), xytext=(3, 3),
                            textcoords="offset points", fontsize=7)  # fmt: skip
        for p in anchors:
            if c in p.mean_gain and p.skill is not None:
                ax.scatter(p.skill, 100 * p.mean_gain[c], marker="s", color=p.colour,
                           label=p.anchor, zorder=3)  # fmt: skip
        skills = [p.skill for p in levels if p.skill is not None]
        xs = np.linspace(min(0.0, *skills), max(1.0, *skills), 50)
        for line in (f for f in fits if f.classifier == c and f.mixed_model):
            m = line.mixed_model
            colour = "black" if line.family is None else display.colour("generator", line.family)
            ax.plot(xs, 100 * (m["intercept"] + m["slope"] * xs), color=colour, linewidth=1,
                    linestyle="-" if line.family is None else "--")  # fmt: skip
        ax.axhline(0, color="gray", linewidth=1)
        ax.set_title(display.classifier(c), fontsize=10)
        ax.set_xlabel("energy-score skill (0 = persistence, 1 = real-vs-real reference)")
        ax.set_ylabel(f"accuracy - {display.control_label} (points)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    figure.tight_layout()
    return figure


CAPTION = (
    "Each snapshot level (its seeds averaged) and anchor against Self (balanced), the subject"
    " the unit: Hodges-Lehmann shift with its exact interval and the ablation points' verdict"
    " rules (reports/README.md). Skill = (E_persistence - E) / (E_persistence - E_real), mean"
    " over intents: 0 = persistence, 1 = the real-vs-real reference (other real windows of the"
    " same context completing the same prompts), which the oracle's real windows are."
)


def dose_section(
    levels: list[DosePoint], each: list[DosePoint], anchors: list[DosePoint],
    fits: list[DoseFit], offsets: list[FamilyOffset], rows: list[dict[str, object]],
    folder: Path, width: int, display: Display,
) -> list[Block]:  # fmt: skip
    """A scaling sweep's findings (its first screen): the sentence, the figure, the table,
    prose wrapped at ``width``; nothing for a sweep without snapshots."""
    if not levels:
        return []
    header, body = dose_grid(rows, display)
    png = save(dose_figure(levels, each, anchors, fits, display), folder / "figures", "dose")
    return [
        Paragraph(dose_sentence(fits, offsets, display), width),
        Image(png.relative_to(folder), "Gain over Self (balanced) against skill"),
        Table(header, body, CAPTION, width),  # a row per level and anchor: below the figure
    ]
