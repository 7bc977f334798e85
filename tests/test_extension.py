"""A new method or generator is one class and one yaml (docs/architecture.md, rule 4).

The method and the generator live in ``tests/extension_parts.py``, their yaml files in a
test's own config folder that Hydra searches (``hydra.searchpath``); nothing in the package
names them. Their runs carry the display blocks as tags, and the report shows them as the
yaml says: its label, and its row in the order ``display.order`` gives. The runs' tags are all
the report reads (it is built outside Hydra, where the package's configs do not know the new
names); runs from before the tags fall back on the package's configs.
"""

from pathlib import Path

import pandas as pd
import pytest

from chatemg.bench.callbacks import JOIN_ENV, SWEEP_ENV
from chatemg.bench.cell import CellResult
from chatemg.bench.job import method_class
from chatemg.bench.naming import job_name
from chatemg.bench.results import log_result
from chatemg.bench.spec import CellSpec
from chatemg.bench.tags import job_tags
from chatemg.cli.report import main as report_main
from chatemg.config import compose_job
from chatemg.report.display import NEUTRAL_COLOUR, UNORDERED, Display
from chatemg.tracking import job_run
from extension_parts import CONFIGS, GENERATOR, LABELS, METHOD
from test_experiments import TINY

from builders import bench, tracking_uri

#: The rows of one classifier, in the order the yamls' display.order gives: Self (10), the new
#: method (15), then the synthetic method's (50) generators: the new one (25), Jitter (30).
ROWS = ["Self", LABELS["method"], LABELS["generator"], "Jitter"]


@pytest.fixture
def conf(tmp_path: Path) -> Path:
    """A config folder holding the new method's and generator's yaml, as a user writes it."""
    folder = tmp_path / "conf"
    for name, text in CONFIGS.items():
        (folder / name).parent.mkdir(parents=True, exist_ok=True)
        (folder / name).write_text(text, encoding="utf-8")
    return folder


def searched(conf: Path) -> str:
    return f"hydra.searchpath=[file://{conf}]"


def method_rows(markdown: str) -> list[str]:
    """The Method column of report.md's first accuracy table."""
    lines = markdown.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("| Classifier | Method |"))
    rows = []
    for line in lines[start + 2 :]:
        if not line.startswith("|"):
            break
        rows.append(line.split("|")[2].strip())
    return rows


def log_cell(uri: str, conf: Path, method: str, generator: str, accuracy: float) -> None:
    """One finished run of a cell, named and tagged by the app's own code (no training)."""
    chosen = ["experiment=single", searched(conf), f"method={method}", "classifier=lda"]
    chosen += [f"generator={generator}"]
    cfg = compose_job(chosen, with_hydra=True)
    choices = cfg.hydra.runtime.choices
    name = job_name(cfg, choices)
    rows = [
        {"subject": s, "recording": f"{s}/r{i}", "accuracy": accuracy + 0.01 * i}
        for s in ("A", "B")
        for i in range(2)
    ]
    with job_run(uri, "chatemg", name, job_tags(cfg, choices, chosen[2:])) as run:
        log_result(run, CellResult(pd.DataFrame(rows)), CellSpec(method_class(cfg)), name)


def test_a_new_method_and_generator_appear_in_a_report_by_their_yamls(conf, tmp_path, monkeypatch):
    uri = tracking_uri(tmp_path)
    monkeypatch.setenv(SWEEP_ENV, "extension")
    for method, generator, accuracy in (
        ("synthetic", "jitter", 0.7), ("synthetic", GENERATOR, 0.6), (METHOD, "chatemg", 0.5),
        ("self", "chatemg", 0.4),
    ):  # fmt: skip
        log_cell(uri, conf, method, generator, accuracy)
    out = tmp_path / "report"
    assert report_main(["--tracking-uri", uri, "--out", str(out)]) == 0
    assert method_rows((out / "report.md").read_text(encoding="utf-8")) == ROWS


def test_runs_without_display_tags_read_the_shipped_configs_and_unknown_names_stand_last():
    runs = pd.DataFrame(
        {
            "method": ["synthetic", "self_balanced", "synthetic", METHOD],
            "generator": ["chatemg", "none", "gone", "none"],
            "classifier": ["rf", "rf", "rf", "rf"],
            "method_label": ["", "", "", LABELS["method"]],  # tagged: only the new method
            "method_order": ["", "", "", "15"],
        }
    )
    display = Display.of(runs)
    assert display.row_label("synthetic", "chatemg") == "ChatEMG"  # from conf/generator
    assert display.row_label("self_balanced", "none") == "Self (balanced)"
    assert display.row_label(METHOD, "none") == LABELS["method"]  # from its runs' tags
    assert display.classifier("rf") == "RF" and display.control == "self_balanced"
    assert display.primary("chatemg") and display.adds_windows("synthetic")
    assert display.row_colour("synthetic", "chatemg") == "C2"
    # a name neither the runs nor the configs know: itself, after every known one, neutral
    assert display.row_label("synthetic", "gone") == "gone"
    assert display.order("generator", "gone") == UNORDERED
    assert display.row_colour("synthetic", "gone") == NEUTRAL_COLOUR
    assert display.row_order(METHOD, "none") < display.row_order("self_balanced", "none")


@pytest.mark.slow
def test_a_new_method_and_generator_run_in_a_sweep_and_its_report(conf, tmp_path):
    """The real path: two multiruns of one sweep (the second joins the first), the report
    written at its end inside the app and again by chatemg-report outside it."""
    tiny = [o for o in TINY if o != "hydra.mode=RUN"]
    common = ["experiment=single", "hydra.mode=MULTIRUN", searched(conf), "classifier=lda"]
    common += [*tiny, f"report.out={tmp_path / 'sweep-report'}"]
    first = bench(tmp_path, *common, f"method=self,{METHOD}")
    assert first.returncode == 0, first.stderr[-3000:]
    sweep = next(line.split()[1].rstrip(":") for line in first.stdout.splitlines()
                 if line.startswith("sweep "))  # fmt: skip
    joined = bench(
        tmp_path, *common, "method=synthetic", f"generator=jitter,{GENERATOR}",
        env={JOIN_ENV: sweep},
    )  # fmt: skip
    assert joined.returncode == 0, joined.stderr[-3000:]
    written = (tmp_path / "sweep-report" / "report.md").read_text(encoding="utf-8")
    assert method_rows(written) == ROWS
    out = tmp_path / "report"
    assert report_main(["--tracking-uri", tracking_uri(tmp_path), "--out", str(out)]) == 0
    assert method_rows((out / "report.md").read_text(encoding="utf-8")) == ROWS
