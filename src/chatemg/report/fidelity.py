"""The report's fidelity section: how generated continuations differ from the real ones.

The quality table says whether a generator beats its baselines; this one says why not
(docs/method.md section 8, :mod:`chatemg.generators.scoring.fidelity`): each measure of the
generated steps beside the same measure of the real continuations of the same prompts, and the NLL
beside the momentum floor, which a model that reads its context must go below. One summary panel per
dataset (the ChatEMG run's ``figures/samples.png``: real against generated continuations, all
8 channels) is named with its run, so the eye can check what the numbers say; it stays in MLflow
with the other per-run panels (a copy per dataset was a tenth of a report folder).
"""

from __future__ import annotations

from pathlib import Path, PurePosixPath

import numpy as np
from mlflow.exceptions import MlflowException
from mlflow.tracking import MlflowClient

from chatemg.intents import INTENTS
from chatemg.report.display import Display
from chatemg.report.document import Block, Cell, Heading, Paragraph, Table
from chatemg.report.formatting import in_brackets
from chatemg.report.quality import QualityRow
from chatemg.report.sweep import Sweep

SAMPLES_ARTIFACT = "figures/samples.png"
#: The lag-1 autocorrelation of the generated changes counts as matching the real one within this.
AC1_TOLERANCE = 0.1
#: (column, generated metric, its real twin or None, how close to it is bold or None)
FIDELITY_COLUMNS = (
    ("AC1 changes", "fidelity/ac1_changes", "fidelity/ac1_changes_real", AC1_TOLERANCE),
    ("Step size", "fidelity/step_size", "fidelity/step_size_real", None),
    ("Std", "fidelity/std", "fidelity/std_real", None),
    ("KS changes", "fidelity/ks_changes", None, None),
    ("Corr. dist.", "fidelity/corr_distance", None, None),
)

CAPTION = (
    "Generated against real continuations of the same query prompts (generated / real; steps"
    " after the prompt, means over channels and recordings). AC1 changes: lag-1"
    " autocorrelation of the one-step changes (real envelopes move in bursts; bold = within"
    f" {AC1_TOLERANCE} of the real); Step size: mean absolute one-step change (values);"
    " Std: standard deviation over the generated steps of a window; KS changes: two-sample"
    " Kolmogorov-Smirnov distance between the generated and real one-step changes (0 ="
    " same distribution); Corr. dist.: Frobenius distance between the generated and real"
    " cross-channel correlation matrices. NLL (momentum floor): teacher-forced cross-entropy"
    " beside a predictor of the next change from the previous one fitted on the training chunks"
    " (bold = below it)."
)


def _number(value: float, digits: int = 2) -> str:
    return "–" if np.isnan(value) else f"{value:.{digits}f}"


def _logged(row: QualityRow, intent: str) -> bool:
    """Whether the row's run logged fidelity measures for ``intent``."""
    return not np.isnan(row.get("fidelity/step_size", intent))


def fidelity_grid(rows: list[QualityRow], display: Display) -> tuple[list[str], list[list[Cell]]]:
    """Header and body: one line per (generator, intent) of the rows that logged fidelity."""
    header = ["Dataset", "Scenario", "Generator", "Intent", *(c[0] for c in FIDELITY_COLUMNS)]
    header.append("NLL (momentum floor)")
    body = []
    for row in rows:
        for intent in INTENTS:
            label = intent.label
            if not _logged(row, label):
                continue
            cells = [
                Cell(row.dataset),
                Cell(row.scenario),
                Cell(display.label("generator", row.generator) + in_brackets(row.variant)),
                Cell(label),
            ]
            for _, metric, twin, tolerance in FIDELITY_COLUMNS:
                value = row.get(metric, label)
                if twin is None:
                    cells.append(Cell(_number(value)))
                    continue
                real = row.get(twin, label)
                close = tolerance is not None and abs(value - real) <= tolerance
                cells.append(Cell(f"{_number(value)} / {_number(real)}", bold=close))
            nll, floor = row.get("nll", label), row.get("nll_floor_momentum", label)
            cells.append(Cell(f"{_number(nll, 3)} ({_number(floor, 3)})", bold=nll < floor))
            body.append(cells)
    return header, body


def _sample_panels(sweep: Sweep, rows: list[QualityRow], display: Display) -> list[Block]:
    """Per dataset, where the samples panel of its first ChatEMG row's run is (a primary
    generator's, the first in display order; of its first row when none is primary): the run
    and its ``figures/samples.png`` in MLflow; nothing where the run logged no panel."""
    chosen: dict[str, QualityRow] = {}
    primary_first = [r for r in rows if display.primary(r.generator)]
    primary_first.sort(key=lambda r: display.order("generator", r.generator))
    for row in primary_first + [r for r in rows if not display.primary(r.generator)]:
        chosen.setdefault(row.dataset, row)
    named = [
        f"{display.label('generator', row.generator)}, {row.scenario} on {dataset}"
        f"{in_brackets(row.variant)}: run {row.run_id}"
        for dataset, row in sorted(chosen.items())
        if _logged_panel(sweep, row.run_id)
    ]
    if not named:
        return []
    return [
        Paragraph(
            f"Sample panels (all 8 channels of real, faint, and generated continuations of a few"
            f" support prompts per intent), the `{SAMPLES_ARTIFACT}` artifact of each run in"
            f" MLflow: {'; '.join(named)}."
        )
    ]


def _logged_panel(sweep: Sweep, run_id: str) -> bool:
    """Whether the run logged the samples panel (a run that is gone has none)."""
    folder = str(PurePosixPath(SAMPLES_ARTIFACT).parent)
    try:
        listed = MlflowClient(tracking_uri=sweep.tracking_uri).list_artifacts(run_id, folder)
    except MlflowException:
        return False
    return any(item.path == SAMPLES_ARTIFACT for item in listed)


def fidelity_section(
    sweep: Sweep, rows: list[QualityRow], folder: Path, display: Display
) -> list[Block]:
    """The section: its table and where the per-dataset sample panels are (nothing if no run
    logged fidelity measures, as sweeps from before them did)."""
    header, body = fidelity_grid(rows, display)
    if not body:
        return []
    shown = [r for r in rows if any(_logged(r, intent.label) for intent in INTENTS)]
    return [
        Heading("Fidelity of the generated continuations"),
        Table(header, body, CAPTION),
        *_sample_panels(sweep, shown, display),
    ]
