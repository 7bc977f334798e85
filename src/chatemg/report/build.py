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
from chatemg.report.plots import ablation_figure, accuracy_figure, quality_figure, save
from chatemg.report.sweep import SETTINGS, Sweep, download_figure
from chatemg.report.tables import (
    AccuracyTable,
    Cell,
    QualityRow,
    accuracy_tables,
    method_label,
    quality_grid,
    quality_rows,
    slug,
)

RUN_FIGURES = (
    ("figures/tsne.png", "t-SNE of channels 1 and 2: synthetic windows and real query windows"),
    ("figures/samples.png", "real support windows beside synthetic ones (dashed: prompt end)"),
    (
        "figures/learning_curves.png",
        "the generators' validation loss per step, each beside its step-change floor (dashed)",
    ),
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
    quality = quality_rows(sweep)
    title = title_of(sweep)
    blocks: list[Block] = [Heading(title, 1), Paragraph(_summary(sweep))]
    blocks += _accuracy_section(tables, folder)
    blocks += _quality_section(quality, folder)
    ablation = ablation_points(sweep)
    blocks += _ablation_section(ablation, folder)
    blocks += _run_figures_section(sweep, folder)
    blocks += _settings_section(sweep)
    blocks += _provenance_section(sweep, command)
    (folder / "report.md").write_text(to_markdown(blocks), encoding="utf-8")
    (folder / "report.html").write_text(to_html(blocks, folder, title), encoding="utf-8")
    numbers = _numbers(sweep, tables, quality, command)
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
    shared = sum(t.scenario == table.scenario for t in tables) > 1
    return table.key if shared else table.scenario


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
    png = save(accuracy_figure(tables), folder / "figures", "accuracy")
    blocks.append(Image(png.relative_to(folder), "Query accuracy per scenario and method"))
    return blocks


def _quality_section(rows: list[QualityRow], folder: Path) -> list[Block]:
    if not rows:
        return []
    header, body = quality_grid(rows)
    caption = (
        "Generator quality on real query windows of each intent, prompted with their first"
        " `prompt_length` steps (the Settings list the value). NLL: teacher-forced"
        " cross-entropy per value (nats) beside the floor, a 'last value + histogram of one-step"
        " changes' predictor fitted on the generator's training chunks (bold = below it)."
        " Energy: energy score (Gneiting & Raftery 2007) of `quality_samples` completions per"
        " prompt, generated steps, all channels, values / 999, a proper score that the true"
        " distribution minimises; beside persistence (repeat the last prompt step), random"
        " walks of real one-step changes and the nearest training windows' continuations (bold"
        " = below persistence and the random walk). NRMSE: the paper's number, of one"
        " completion: it carries the variance of the sample and of the real continuation, so"
        " even a perfect sampler scores about sqrt(2) x a point forecast at the conditional"
        " mean and need not beat persistence. Discr.: |0.5 - held-out accuracy| of a logistic"
        " regression telling real from synthetic continuations (0 = indistinguishable). TSTR:"
        " query accuracy (%) of the run's classifier trained on synthetic windows only."
        " Augmentations perturb the real continuation: their scores measure how far they"
        " stray from the real data, not forecasts."
    )
    return _table_and_figure(
        "Synthetic data quality", Table(header, body, caption), quality_figure(rows),
        folder, "quality", "Energy score per intent, each generator beside the baselines",
    )  # fmt: skip


def _ablation_section(points: list[AblationPoint], folder: Path) -> list[Block]:
    if not points:
        return []
    header, body = ablation_grid(points)
    caption = (
        "One design choice at a time (every other setting the sweep's baseline). Accuracy ="
        " mean ± std over intent-inferral recordings (%); p (> Self) = one-sided Wilcoxon"
        " rank-sum p-value that the row's per-recording accuracies exceed Self's with the same"
        " classifier (bold < 0.05); NRMSE = mean over intents of the generated steps."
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
    for generator, runs in sweep.runs.groupby("generator", sort=True):
        losses = runs.filter(regex=r"^metrics\.generator/.*val_loss$").stack().dropna()
        if len(losses):
            text = f"{losses.mean():.2f} (min {losses.min():.2f}, {len(losses)} models)"
            rows.append([Cell(f"{generator}: final validation loss"), Cell(text)])
    caption = (
        "Settings of this sweep's runs (all values seen). The paper: 1000 synthetic windows per"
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
    sweep: Sweep, tables: list[AccuracyTable], quality: list[QualityRow], command: str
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
                "rows": [
                    {
                        "classifier": r.classifier,
                        "method": r.method,
                        "run_id": r.run_id,
                        "subject_mean": r.subject_mean,
                        "subject_std": r.subject_std,
                        "average": r.average,
                        "p_values": r.p_values,
                    }
                    for r in t.rows
                ],
            }
            for t in tables
        ],
        "quality": [vars(row) for row in quality],
    }
