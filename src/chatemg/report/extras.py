"""The heavy parts of a report — one-file HTML, per-run panels — kept in MLflow, not in git.

A committed report folder must stay small (it is regenerated with every sweep, and git keeps
every version), while the HTML embeds every figure and the per-run t-SNE and sample panels
are already artifacts of their runs. On request they are built in a temporary folder and
logged as artifacts of one *report run* in the sweep's experiment, tagged ``report_of`` with
the sweep id, so the MLflow UI shows the report beside the runs it summarises.
"""

from __future__ import annotations

import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

from chatemg.provenance import git_sha
from chatemg.report.document import Block, Cell, Heading, Image, Table, to_html
from chatemg.report.formatting import in_brackets, slug
from chatemg.report.sweep import Sweep, download_figure
from chatemg.tracking import NO_GENERATOR, job_run

RUN_FIGURES = (
    ("figures/tsne.png", "t-SNE of channels 1 and 2: synthetic windows and real query windows"),
    ("figures/samples.png", "real and generated continuations of support prompts, 8 channels"),
    (
        "figures/learning_curves.png",
        "the generators' validation loss per step, each beside its step-change floor (dashed)",
    ),
)
REPORT_OF_TAG = "report_of"


@dataclass(frozen=True)
class PanelRun:
    """The synthetic run whose panels stand for one (dataset, scenario, variant, generator)."""

    where: str  # "condition on simulated (variant), ChatEMG"
    stem: str  # file-name stem of its panels in the HTML bundle
    run_id: str
    run_name: str


def panel_runs(sweep: Sweep) -> list[PanelRun]:
    """One synthetic run per (dataset, scenario, variant, generator), first by name."""
    synthetic = sweep.runs[sweep.runs["generator"] != NO_GENERATOR].sort_values("run_name")
    panels = []
    keys = ["dataset", "scenario", "variant", "generator"]
    for (dataset, scenario, variant, generator), group in synthetic.groupby(keys, sort=True):
        run = group.iloc[0]
        where = f"{scenario} on {dataset}" + in_brackets(variant)
        stem = "-".join(filter(None, [scenario, dataset, slug(variant), generator]))
        label = f"{where}, {sweep.display.label('generator', generator)}"
        panels.append(PanelRun(label, stem, run["run_id"], run["run_name"]))
    return panels


def publish_extras(
    sweep: Sweep,
    blocks: list[Block],
    folder: Path,
    panels: list[PanelRun],
    title: str,
    command: str,
    html: bool,
) -> str:
    """Log the panels (and, with ``html``, the HTML report) in a report run; its run id.

    ``blocks`` are the report's sections so far, whose images live in ``folder``.
    """
    with tempfile.TemporaryDirectory() as tmp:
        bundle = Path(tmp)
        shutil.copytree(folder / "figures", bundle / "figures", dirs_exist_ok=True)
        panel_blocks: list[Block] = [Heading("Synthetic windows (from the runs' artifacts)")]
        for panel in panels:
            for artifact, what in RUN_FIGURES:
                destination = bundle / "figures" / "runs" / panel.stem
                path = download_figure(sweep, panel.run_id, artifact, destination)
                if path is not None:
                    caption = f"{panel.where}: {what} (run {panel.run_name})"
                    panel_blocks.append(Image(path.relative_to(bundle), caption))
        if html:
            page = to_html([*blocks, *panel_blocks], bundle, title)
            (bundle / "report.html").write_text(page, encoding="utf-8")
        tags = {REPORT_OF_TAG: sweep.sweep_id, "command": command, "git_sha": git_sha()}
        name = f"report/{sweep.sweep_id}"
        with job_run(sweep.tracking_uri, sweep.experiment, name, tags) as run:
            if html:
                run.log_artifact(bundle / "report.html", "report")
            runs_folder = bundle / "figures" / "runs"
            if runs_folder.is_dir():
                run.client.log_artifacts(run.run_id, str(runs_folder), "report/figures/runs")
            return run.run_id


def panels_section(panels: list[PanelRun], report_run: str | None) -> list[Block]:
    """Where the t-SNE and sample panels are: artifacts of the runs named here."""
    if not panels:
        return []
    rows = [
        [
            Cell(p.where),
            Cell(p.run_name),
            Cell(p.run_id),
            Cell(", ".join(a for a, _ in RUN_FIGURES)),
        ]
        for p in panels
    ]
    caption = (
        "Per-run panels (t-SNE of synthetic and real query windows; real and generated"
        " continuations of support prompts) are MLflow artifacts of these runs, not part of"
        " this folder."
    )
    if report_run:
        caption += (
            f" The one-file HTML report with every panel embedded is an artifact of report run"
            f" {report_run}."
        )
    else:
        caption += " `chatemg-report --html --run-figures` logs them all in one report run."
    return [
        Heading("Synthetic windows"),
        Table(["Cell", "Run", "MLflow run id", "Artifacts"], rows, caption),
    ]
