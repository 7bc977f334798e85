"""Write a sweep's report folder: Markdown, LaTeX tables, summary figures, numbers, provenance.

The folder is what a repository commits, so it stays small: ``report.md`` (its findings
first, :mod:`chatemg.report.findings`, then the details a reader checks them by),
``appendix.md`` (every other table and comparison, the runs), ``report.json``,
``tables/*.tex`` and the summary figures as PNG. The self-contained HTML and the per-run
t-SNE and sample panels (megabytes, and already artifacts of their runs) are built only on
request and logged to MLflow as artifacts of a *report run* in the sweep's experiment, which
the Markdown names. The folder is built beside its destination and renamed into place only
when complete, so a failure (bad runs, a full disk, a tracking error) never leaves a
half-written report nor replaces a good one.
"""

from __future__ import annotations

import json
import os
import re
import shlex
import shutil
import tempfile
from pathlib import Path

import pandas as pd

from chatemg import paper
from chatemg.report.ablation import (
    ablation_findings,
    ablation_points,
    ablation_section,
    ablation_summary,
    value_order,
)
from chatemg.report.accuracy import (
    APPENDIX_ONLY,
    TABLES_ONLY,
    WITH_COMPARISONS,
    AccuracyTable,
    accuracy_files,
    accuracy_section,
    accuracy_tables,
    primary_labels,
    table_blocks,
    table_numbers,
)
from chatemg.report.combined import (
    CombinedRow,
    combined_appendix,
    combined_comparisons,
    combined_pointer,
    combined_section,
)
from chatemg.report.confirmatory import family_sections, first_screen
from chatemg.report.design import DecidedRow, Design, decided_rows, row_numbers, sweep_design
from chatemg.report.document import (
    APPENDIX,
    FIRST_SCREEN_WIDTH,
    GLOSSARY,
    Block,
    Cell,
    Code,
    Heading,
    Paragraph,
    Table,
    to_markdown,
)
from chatemg.report.dose import dose_points, dose_section, dose_summary
from chatemg.report.dose_fit import dose_fits, family_offsets
from chatemg.report.extras import panel_runs, panels_section, publish_extras
from chatemg.report.fidelity import fidelity_section
from chatemg.report.findings import (
    DIRTY,
    findings,
    findings_section,
    opening,
    run_commits,
)
from chatemg.report.headroom import ShareRow, headroom_shares
from chatemg.report.quality import QualityRow, quality_appendix, quality_rows, quality_section
from chatemg.report.sweep import SETTINGS, ReportError, Sweep
from chatemg.stats import INTERVAL_METHOD, MARGIN
from chatemg.tracking import portable_uri


def write_report(
    sweep: Sweep,
    out: Path,
    html: bool = False,
    run_figures: bool = False,
    margin: float = MARGIN,
) -> Path:
    """Build the report of ``sweep`` and move it to ``out`` (replacing an older one there).

    ``html`` and ``run_figures`` also build the one-file HTML report and the per-run panels
    and log them to MLflow (see the module doc); the folder itself never holds them.
    ``margin`` (accuracy units) is the smallest difference that matters, which the
    equivalence verdicts are read at.
    """
    if not 0 < margin < 1:
        raise ReportError(f"margin must lie between 0 and 1 (accuracy units), got {margin}")
    command = rebuild_command(sweep.tracking_uri, sweep.experiment, sweep.sweep_id, out, margin)
    out = Path(out).resolve()
    out.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{out.name}.building-", dir=out.parent))
    try:
        _build(sweep, staging, command, html, run_figures, margin)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    if out.exists():
        retired = Path(tempfile.mkdtemp(prefix=f".{out.name}.old-", dir=out.parent))
        out.rename(retired / out.name)
        staging.rename(out)
        shutil.rmtree(retired, ignore_errors=True)
    else:
        staging.rename(out)
    return out / "report.md"


def rebuild_command(
    tracking_uri: str, experiment: str, sweep_id: str, out: Path, margin: float = MARGIN
) -> str:
    """The ``chatemg-report`` call that rebuilds a report, with no machine path in it."""
    folder = os.path.relpath(Path(out).resolve(), Path.cwd())
    chosen = [] if margin == MARGIN else ["--margin", f"{100 * margin:g}"]
    return shlex.join(
        ["chatemg-report", "--tracking-uri", portable_uri(tracking_uri), "--experiment",
         experiment, "--sweep-id", sweep_id, "--out", folder, *chosen]
    )  # fmt: skip


def title_of(sweep: Sweep) -> str:
    kinds = sweep.simulated
    data = (
        "SIMULATED data" if kinds == {True}
        else "real data" if kinds == {False}
        else "simulated and real data (never in one table)"
    )  # fmt: skip
    return f"chatemg report: sweep {sweep.sweep_id} ({data})"


def _build(
    sweep: Sweep, folder: Path, command: str, html: bool, run_figures: bool, margin: float
) -> None:
    display = sweep.display
    tables = accuracy_tables(sweep, margin)
    combined = combined_comparisons(tables, margin)
    quality = quality_rows(sweep)
    headline = findings(tables, margin)
    levels, models, anchors = dose_points(sweep)
    fits, offsets = dose_fits(levels), family_offsets(levels)
    dose_rows = dose_summary(levels, anchors, margin)
    title = title_of(sweep)
    (folder / "tables").mkdir()
    blocks: list[Block] = [Heading(title, 1)]
    dose = dose_section(
        levels, models, anchors, fits, offsets, dose_rows, folder, FIRST_SCREEN_WIDTH, display
    )
    ablation = ablation_points(sweep, margin)
    first = dose + ablation_findings(ablation, folder, display)
    design = sweep_design(sweep)
    decisions = decided_rows(tables, design, margin) if design else []
    room = design.headroom if design else None
    shares = headroom_shares(tables, *room, design.classifiers) if room else []
    if design:  # a confirmatory sweep: its design's families, nothing chosen after the run
        blocks += first_screen(design, decisions, shares, opening(sweep), folder, display)
    else:
        blocks += findings_section(sweep, headline, combined, folder, first)
    blocks += [Heading("Details"), Paragraph(_summary(sweep))]
    blocks += family_sections(decisions, shares, display, ("secondary",))
    figures = accuracy_files(tables, folder)
    shown = APPENDIX_ONLY if ablation else WITH_COMPARISONS
    accuracy = accuracy_section(tables, shown, figures, display)
    pooled = combined_section(combined, folder, display, primary_labels(tables))
    rest = quality_section(quality, folder, display)
    rest += ablation_section(ablation, display) + _settings_section(sweep)

    def over_budget() -> bool:
        return len(to_markdown(blocks + accuracy + pooled + rest).encode()) > REPORT_MD_BUDGET

    if over_budget():  # first the paired comparisons go to the appendix, then the pooled ones
        accuracy = accuracy_section(tables, TABLES_ONLY, figures, display)
    if over_budget():
        pooled = combined_pointer(pooled)
    blocks += accuracy + pooled + rest
    panels = panel_runs(sweep)
    appendix = _appendix(sweep, tables, combined, title)
    appendix += family_sections(decisions, [], display, ("exploratory",))
    appendix += quality_appendix(quality, display)
    appendix += fidelity_section(sweep, quality, folder, display)
    report_run = None
    if html or run_figures:
        report_run = publish_extras(sweep, blocks + appendix, folder, panels, title, command, html)
    appendix += panels_section(panels, report_run)
    appendix += _runs_section(sweep)
    blocks += _provenance_section(sweep, command, report_run)
    (folder / "report.md").write_text(to_markdown(blocks), encoding="utf-8")
    (folder / APPENDIX).write_text(to_markdown(appendix), encoding="utf-8")
    numbers = _numbers(sweep, tables, quality, command)
    numbers["margin"] = margin
    # the headline's rows, a scaling sweep's points against Self (balanced), an ablation's
    # points against Self
    summary = [row.numbers() for row in headline] + dose_rows + ablation_summary(ablation)
    numbers["summary"] = summary
    if design:  # the primary family is the summary; the others beside it
        numbers |= _design_numbers(design, decisions, shares, summary)
    numbers["report_run_id"] = report_run
    # a combination of one table repeats that table's comparisons (its p the table's mid-p)
    numbers["combined"] = [row.numbers() for row in combined if row.pooled]
    numbers["ablation"] = [vars(point) for point in ablation]
    if levels:  # a scaling sweep's dose-response (chatemg.report.dose, .dose_fit)
        numbers["points"] = [point.numbers() for point in [*levels, *models, *anchors]]
        for key in ("trend", "mixed_model", "zero_crossing"):
            numbers[key] = {fit.key: getattr(fit, key) for fit in fits}
        numbers["family_offset"] = [vars(offset) for offset in offsets]
    numbers = without_key(numbers, "interval_method") | {"interval_method": INTERVAL_METHOD}
    # indent 0: a line per value, so a regenerated report diffs by line, without the nesting
    # blanks (a fifth of the file at 8 subjects x 3 scenarios x 4 metrics)
    (folder / "report.json").write_text(json.dumps(numbers, indent=0) + "\n", encoding="utf-8")


def _design_numbers(
    design: Design, decisions: list[DecidedRow], shares: list[ShareRow], headline: list
) -> dict[str, object]:
    """A confirmatory sweep's report.json entries: its design, its primary family as the
    summary, the exploratory headline beside it, the other families, the headroom shares."""
    numbers: dict[str, object] = {
        "design": {"name": design.name, "kind": design.kind, "registered": design.registered},
        "summary": [row_numbers(r) for r in decisions if r.family == "primary"],
        "headline": headline,
    }
    for name in ("secondary", "exploratory"):
        numbers[name] = [row_numbers(r) for r in decisions if r.family == name]
    return numbers | {"headroom_share": [vars(r) for r in shares]}


def without_key(value: object, key: str) -> object:
    """``value`` with ``key`` dropped from every mapping in it: a constant every comparison
    carries (the interval method) is stated once at report.json's top instead, a tenth of a
    report with many variants."""
    if isinstance(value, dict):
        return {k: without_key(v, key) for k, v in value.items() if k != key}
    if isinstance(value, list):
        return [without_key(v, key) for v in value]
    return value


def _summary(sweep: Sweep) -> str:
    datasets = ", ".join(sorted(set(sweep.runs["dataset"])))
    text = (
        f"{len(sweep.runs)} finished MLflow runs of experiment `{sweep.experiment}` on"
        f" {datasets}. Every number below is recomputed from those runs' per-recording results"
        " (`results/recordings.csv`) and metrics; nothing is typed by hand."
    )
    if sweep.failed:
        text += (
            f" Not included ({len(sweep.failed)} runs did not finish): {', '.join(sweep.failed)}."
        )
    return text


#: report.md's size before its provenance (issue 35: a report a reader opens is under 40 KB;
#: the provenance adds about 1 KB)
REPORT_MD_BUDGET = 38_000


def _appendix(
    sweep: Sweep, tables: list[AccuracyTable], combined: list[CombinedRow], title: str
) -> list[Block]:
    """Every table with every one of its comparisons, and every combined comparison."""
    blocks: list[Block] = [
        Heading(f"Appendix: {title}", 1),
        Paragraph(
            "Every accuracy table of the sweep (all query windows, single-intent ones, and each"
            " one's balanced accuracy) with every pair it compares, synthetic minus baseline;"
            " [report.md](report.md) holds the findings. Definitions:"
            f" [reports/README.md]({GLOSSARY})."
        ),
    ]
    for index, table in enumerate(tables):
        blocks += table_blocks(table, first=index == 0)
    blocks += combined_appendix(combined, sweep.display)
    return blocks


def settings(sweep: Sweep) -> dict[str, list[str]]:
    """Every value each protocol setting (:data:`SETTINGS`) took in the sweep's runs, in
    order (report.json ``settings``; the Settings table); settings no run logged left out."""
    values = {
        key: sorted({str(v) for v in sweep.runs[f"params.{key}"] if v != ""}, key=value_order)
        for key in SETTINGS
    }
    return {key: found for key, found in values.items() if found}


def _settings_section(sweep: Sweep) -> list[Block]:
    """The protocol settings of the runs, and how far the sweep's generators were trained."""
    rows = [[Cell(key), Cell(", ".join(values))] for key, values in settings(sweep).items()]
    adapted = sweep.recordings.groupby(["scenario", "dataset"], sort=True)
    for (scenario, dataset), results in adapted:
        text = (
            f"{results['subject'].nunique()} subjects, {results['recording'].nunique()} recordings"
        )
        rows.append([Cell(f"adapted to: {scenario} on {dataset}"), Cell(text)])
    for generator, runs in sweep.runs.groupby("generator", sort=True):
        losses = runs.filter(regex=r"^metrics\.generator/.*val_loss$").stack().dropna()
        if len(losses):
            text = f"{losses.mean():.2f} (min {losses.min():.2f}, {len(losses)} models)"
            rows.append([Cell(f"{generator}: final validation loss"), Cell(text)])
    caption = (
        "Settings of this sweep's runs (all values seen); adapted to = the intent-inferral"
        f" subjects and recordings scored per scenario. The paper: {paper.N_SYNTHETIC} synthetic"
        f" windows per intent, prompts of {paper.PROMPT_LENGTH} steps in windows of"
        f" {paper.WINDOW_LENGTH}, {paper.SUBJECTS} held-out subjects, generators trained to"
        " convergence. Validation loss: cross-entropy over 1000 bins (ln 1000 ="
        " 6.91 for a uniform guess) or the variational loss, at the end of each training."
    )
    return [Heading("Settings"), Table(["Setting", "Value"], rows, caption)] if rows else []


def _portable(command: str) -> str:
    """A benchmark command without the machine path a ``tracking.uri=`` override may hold (a
    multirun that joined the sweep from another folder): the tracking URI line names the
    store."""
    return re.sub(r"(tracking\.uri=)\S+", r"\1<the tracking URI>", command)


def _provenance_section(sweep: Sweep, command: str, report_run: str | None) -> list[Block]:
    shas = ", ".join(sorted(set(sweep.runs["git_sha"])))
    commands = "\n".join(f"  {_portable(c)}" for c in sorted(set(sweep.runs["command"])) if c)
    lines = [
        f"tracking URI : {portable_uri(sweep.tracking_uri)} (relative to the launch folder)",
        f"experiment   : {sweep.experiment}",
        f"sweep id     : {sweep.sweep_id}",
        f"git sha      : {shas}" + (" (more than one commit)" if "," in shas else ""),
        f"datasets     : {', '.join(sorted(set(sweep.runs['dataset'])))}",
        f"simulated    : {', '.join(str(s).lower() for s in sorted(sweep.simulated))}",
        f"wall time    : {_wall_minutes(sweep)} (first run's start to last run's end)",
        f"report       : {command}",
        f"benchmark    :\n{commands}",
    ]
    return [
        Heading("Provenance"),
        Code("\n".join(lines)),
        Paragraph(
            f"Every run, its MLflow id and status: [{APPENDIX}]({APPENDIX})."
            + (
                f" The HTML report and the per-run panels: MLflow report run {report_run}."
                if report_run
                else ""
            )
        ),
    ]


def _runs_section(sweep: Sweep) -> list[Block]:
    runs = [[Cell(r.run_name), Cell(r.run_id), Cell("FINISHED")] for r in sweep.runs.itertuples()]
    runs += [[Cell(name), Cell("–"), Cell("not included")] for name in sweep.failed]
    return [Heading("Runs"), Table(["Run", "MLflow run id", "Status"], runs)]


def _wall_minutes(sweep: Sweep) -> str:
    span = (sweep.runs["end_ms"].max() - sweep.runs["start_ms"].min()) / 60_000
    return f"{span:.1f} min" if pd.notna(span) else "unknown"


def _numbers(
    sweep: Sweep, tables: list[AccuracyTable], quality: list[QualityRow], command: str
) -> dict[str, object]:
    """The report's numbers unrounded, for scripts and for checking against MLflow."""
    return {
        "title": title_of(sweep),
        "tracking_uri": portable_uri(sweep.tracking_uri),
        "experiment": sweep.experiment,
        "sweep_id": sweep.sweep_id,
        "command": command,
        "commits": run_commits(sweep.runs),
        "dirty_runs": int(sweep.runs["git_sha"].str.endswith(DIRTY).sum()),
        "settings": settings(sweep),
        "tables": [table_numbers(sweep, t) for t in tables],
        "quality": [vars(row) for row in quality],
    }
