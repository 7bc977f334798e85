"""Write a sweep's report folder: Markdown, HTML, LaTeX tables, figures, numbers, provenance.

The folder is built beside its destination and renamed into place only when complete, so a
failure (bad runs, a full disk) never leaves a half-written report nor replaces a good one.
"""

from __future__ import annotations

import json
import shutil
import tempfile
from pathlib import Path

import pandas as pd
from matplotlib.figure import Figure

from chatemg.report.ablation import AblationPoint, ablation_grid, ablation_points
from chatemg.report.document import (
    Block,
    Code,
    Heading,
    Image,
    Paragraph,
    Table,
    to_html,
    to_latex,
    to_markdown,
)
from chatemg.report.plots import (
    ablation_figure,
    accuracy_figure,
    forest_figure,
    nrmse_figure,
    save,
)
from chatemg.report.sweep import SETTINGS, Sweep, download_figure
from chatemg.report.tables import (
    AccuracyTable,
    Cell,
    CombinedRow,
    NrmseRow,
    accuracy_tables,
    combined_comparisons,
    combined_grid,
    method_label,
    nrmse_grid,
    nrmse_rows,
    slug,
)

RUN_FIGURES = (
    ("figures/tsne.png", "t-SNE of channels 1 and 2: synthetic windows and real query windows"),
    ("figures/samples.png", "real support windows beside synthetic ones (dashed: prompt end)"),
)


def write_report(sweep: Sweep, out: Path, command: str) -> Path:
    """Build the report of ``sweep`` and move it to ``out`` (replacing an older one there)."""
    out = Path(out).resolve()  # artifacts download to absolute paths; keep them comparable
    out.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{out.name}.building-", dir=out.parent))
    try:
        _build(sweep, staging, command)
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


def title_of(sweep: Sweep) -> str:
    kinds = sweep.simulated
    data = (
        "SIMULATED data" if kinds == {True}
        else "real data" if kinds == {False}
        else "simulated and real data (never in one table)"
    )  # fmt: skip
    return f"chatemg report: sweep {sweep.sweep_id} ({data})"


def _build(sweep: Sweep, folder: Path, command: str) -> None:
    tables = accuracy_tables(sweep)
    combined = combined_comparisons(tables)
    nrmse = nrmse_rows(sweep)
    title = title_of(sweep)
    blocks: list[Block] = [Heading(title, 1), Paragraph(_summary(sweep))]
    blocks += _accuracy_section(tables, folder)
    blocks += _combined_section(combined, folder)
    blocks += _nrmse_section(nrmse, folder)
    ablation = ablation_points(sweep)
    blocks += _ablation_section(ablation, folder)
    blocks += _run_figures_section(sweep, folder)
    blocks += _settings_section(sweep)
    blocks += _provenance_section(sweep, command)
    (folder / "report.md").write_text(to_markdown(blocks), encoding="utf-8")
    (folder / "report.html").write_text(to_html(blocks, folder, title), encoding="utf-8")
    numbers = _numbers(sweep, tables, nrmse, command)
    numbers["combined"] = [row.numbers() for row in combined]
    numbers["ablation"] = [vars(point) for point in ablation]
    (folder / "report.json").write_text(json.dumps(numbers, indent=1) + "\n", encoding="utf-8")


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


def _table_stem(table: AccuracyTable, tables: list[AccuracyTable]) -> str:
    """``<scenario>[-pure]`` when one table per scenario and metric, else the table's key."""
    shared = sum((t.scenario, t.metric) == (table.scenario, table.metric) for t in tables) > 1
    pure = "-pure" if table.metric == "accuracy_pure" else ""
    return table.key if shared else f"{table.scenario}{pure}"


def _accuracy_section(tables: list[AccuracyTable], folder: Path) -> list[Block]:
    blocks: list[Block] = [Heading("Query accuracy")]
    (folder / "tables").mkdir()
    for table in tables:
        blocks.append(Heading(table.title, 3))
        header, body = table.header(), table.grid()
        blocks.append(Table(header, body, table.legend()))
        stem = _table_stem(table, tables)
        caption = f"{table.title}. {table.legend()}"
        latex = to_latex(header, body, caption, f"tab:{stem}")
        (folder / "tables" / f"{stem}.tex").write_text(latex, encoding="utf-8")
        header, body = table.comparison_grid()
        if body:
            blocks.append(Table(header, body, COMPARISON_CAPTION))
    for metric, what in (("accuracy", ""), ("accuracy_pure", " (single-intent query windows)")):
        shown = [t for t in tables if t.metric == metric]
        if shown:
            png = save(accuracy_figure(shown), folder / "figures", metric.replace("_", "-"))
            alt = f"Query accuracy per scenario and method{what}"
            blocks.append(Image(png.relative_to(folder), alt))
    return blocks


COMPARISON_CAPTION = (
    "Paired comparisons of the table: Δ = mean over the recordings both methods were scored on"
    " of (synthetic - baseline) accuracy, percentage points, with its 95 % percentile-bootstrap"
    " interval (bold: above 0); effect d_z = mean / std of those differences; p signed-rank ="
    " one-sided Wilcoxon signed-rank (exact sign flips up to 16 recordings); p Holm = the same,"
    " Holm-adjusted over the table's comparisons (bold < 0.05); p rank-sum = the paper's test"
    " (unpaired, one-sided, uncorrected)."
)


def _combined_section(rows: list[CombinedRow], folder: Path) -> list[Block]:
    """Each comparison combined over the sweep's scenarios and datasets, and its forest plot."""
    if not rows:
        return []
    header, body = combined_grid(rows)
    caption = (
        "Each comparison over the tables (scenarios, datasets) of one variant and metric: Δ ="
        " mean difference over all their recordings with a stratified-bootstrap 95 % interval"
        " (bold: above 0), effect = sqrt(n)-weighted mean of the tables' d_z, p Stouffer ="
        " the tables' one-sided signed-rank p-values combined with weights sqrt(recordings),"
        " p Holm = Holm over the comparisons of one variant and metric (bold < 0.05)."
    )
    blocks: list[Block] = [Heading("Comparisons combined over scenarios and datasets")]
    blocks.append(Table(header, body, caption))
    for metric in dict.fromkeys(r.metric for r in rows):
        stem = "forest" if metric == "accuracy" else f"forest-{metric.replace('_', '-')}"
        png = save(forest_figure([r for r in rows if r.metric == metric]), folder / "figures", stem)
        blocks.append(Image(png.relative_to(folder), f"Forest plot of the comparisons ({metric})"))
    return blocks


def _nrmse_section(rows: list[NrmseRow], folder: Path) -> list[Block]:
    if not rows:
        return []
    header, body = nrmse_grid(rows)
    caption = (
        "NRMSE of the generated steps (prompt 150 -> window end) against the real continuation,"
        " generator / persistence forecast (repeat the last prompt step); bold = the generator"
        " beats persistence. Augmentations (jitter, warps) perturb the whole real window, its"
        " continuation included: their NRMSE measures how far they stray from the real data,"
        " not how well they forecast it."
    )
    return _table_and_figure(
        "Synthetic data quality (NRMSE)", Table(header, body, caption), nrmse_figure(rows),
        folder, "nrmse", "NRMSE per intent, each generator beside persistence",
    )  # fmt: skip


def _ablation_section(points: list[AblationPoint], folder: Path) -> list[Block]:
    if not points:
        return []
    header, body = ablation_grid(points)
    caption = (
        "One design choice at a time (every other setting the sweep's baseline). Accuracy ="
        " mean ± std over intent-inferral recordings (%); p Holm (> Self) = one-sided Wilcoxon"
        " signed-rank p-value that the row beats Self with the same classifier on the same"
        " recordings, Holm-adjusted over the table's rows (bold < 0.05; report.json also"
        " holds the unadjusted p, the paper's rank-sum p, the mean difference and its 95 %"
        " bootstrap interval); NRMSE = mean over intents of the generated steps."
    )
    return _table_and_figure(
        "Design choices (ablation)", Table(header, body, caption), ablation_figure(points),
        folder, "ablation", "Accuracy and NRMSE against each design choice",
    )  # fmt: skip


def _table_and_figure(
    heading: str, table: Table, figure: Figure, folder: Path, stem: str, alt: str
) -> list[Block]:
    """A section of one table and its figure (saved as figures/<stem>.png and .pdf)."""
    png = save(figure, folder / "figures", stem)
    return [Heading(heading), table, Image(png.relative_to(folder), alt)]


def _run_figures_section(sweep: Sweep, folder: Path) -> list[Block]:
    """The t-SNE and sample panels of one synthetic run per (dataset, scenario, generator)."""
    synthetic = sweep.runs[sweep.runs["method"] == "synthetic"].sort_values("run_name")
    blocks: list[Block] = []
    keys = ["dataset", "scenario", "variant", "generator"]
    for (dataset, scenario, variant, generator), group in synthetic.groupby(keys, sort=True):
        run = group.iloc[0]
        for artifact, what in RUN_FIGURES:
            name = "-".join(filter(None, [scenario, dataset, slug(variant), generator]))
            path = download_figure(
                sweep, run["run_id"], artifact, folder / "figures" / "runs" / name
            )
            if path is not None:
                where = f"{scenario} on {dataset}" + (f" ({variant})" if variant else "")
                caption = (
                    f"{where}, {method_label('synthetic', generator)}: {what}"
                    f" (run {run['run_name']})"
                )
                blocks.append(Image(path.relative_to(folder), caption))
    return [Heading("Synthetic windows (from the runs' artifacts)"), *blocks] if blocks else []


def _settings_section(sweep: Sweep) -> list[Block]:
    """The protocol settings of the runs, and how far the sweep's generators were trained."""
    rows = []
    for key in SETTINGS:
        values = sorted({str(v) for v in sweep.runs[f"params.{key}"] if v != ""})
        if values:
            rows.append([Cell(key), Cell(", ".join(values))])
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
        " subjects and recordings scored per scenario. The paper: 1000 synthetic windows per"
        " intent, prompts of 150 steps in windows of 256, 5 held-out subjects, generators"
        " trained to convergence. Validation loss: cross-entropy over 1000 bins (ln 1000 ="
        " 6.91 for a uniform guess) or the variational loss, at the end of each training."
    )
    return [Heading("Settings"), Table(["Setting", "Value"], rows, caption)] if rows else []


def _provenance_section(sweep: Sweep, command: str) -> list[Block]:
    shas = ", ".join(sorted(set(sweep.runs["git_sha"])))
    commands = "\n".join(f"  {c}" for c in sorted(set(sweep.runs["command"])) if c)
    lines = [
        f"tracking URI : {sweep.tracking_uri}",
        f"experiment   : {sweep.experiment}",
        f"sweep id     : {sweep.sweep_id}",
        f"git sha      : {shas}",
        f"datasets     : {', '.join(sorted(set(sweep.runs['dataset'])))}",
        f"simulated    : {', '.join(str(s).lower() for s in sorted(sweep.simulated))}",
        f"wall time    : {_wall_minutes(sweep)} (first run's start to last run's end)",
        f"report       : {command}",
        f"benchmark    :\n{commands}",
    ]
    runs = [[Cell(r.run_name), Cell(r.run_id), Cell("FINISHED")] for r in sweep.runs.itertuples()]
    runs += [[Cell(name), Cell("–"), Cell("not included")] for name in sweep.failed]
    return [
        Heading("Provenance"),
        Code("\n".join(lines)),
        Table(["Run", "MLflow run id", "Status"], runs),
    ]


def _wall_minutes(sweep: Sweep) -> str:
    span = (sweep.runs["end_ms"].max() - sweep.runs["start_ms"].min()) / 60_000
    return f"{span:.1f} min" if pd.notna(span) else "unknown"


def _numbers(
    sweep: Sweep, tables: list[AccuracyTable], nrmse: list[NrmseRow], command: str
) -> dict[str, object]:
    """The report's numbers unrounded, for scripts and for checking against MLflow."""
    return {
        "title": title_of(sweep),
        "tracking_uri": sweep.tracking_uri,
        "experiment": sweep.experiment,
        "sweep_id": sweep.sweep_id,
        "command": command,
        "tables": [
            {
                "dataset": t.dataset,
                "scenario": t.scenario,
                "variant": t.variant,
                "simulated": t.simulated,
                "subjects": list(t.subjects),
                "metric": t.metric,
                "rows": [
                    {
                        "classifier": r.classifier,
                        "method": r.method,
                        "run_id": r.run_id,
                        "subject_mean": r.subject_mean,
                        "subject_std": r.subject_std,
                        "average": r.average,
                        "comparisons": {k: c.numbers() for k, c in r.comparisons.items()},
                    }
                    for r in t.rows
                ],
            }
            for t in tables
        ],
        "nrmse": [vars(row) for row in nrmse],
    }
