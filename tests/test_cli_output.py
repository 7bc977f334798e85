"""What the commands show a person: addresses that open the runs table, progress that suits
where the output goes (a bar on a terminal, one line per finished training in a log file)."""

import importlib
import importlib.metadata
import logging
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest
from mlflow.tracking import MlflowClient

from chatemg.bench import app
from chatemg.bench.app import main as bench_main
from chatemg.cli.common import run_command
from chatemg.generators.networks.model import ChatEMG, preset
from chatemg.generators.networks.recipe import TrainConfig
from chatemg.generators.networks.training import train_generator
from chatemg.lightning_support import progress
from chatemg.tracking import browse_line, runs_url

from builders import tracking_uri


def test_a_servers_address_opens_the_runs_table():
    uri = "http://trackinghost:5000/"
    assert runs_url(uri, "3") == (
        "http://trackinghost:5000/#/experiments/3?workflowType=machine_learning"
    )
    assert runs_url(uri, "3", "abc") == (
        "http://trackinghost:5000/#/experiments/3/runs/abc?workflowType=machine_learning"
    )


def test_a_sqlite_store_is_browsed_through_mlflow_ui(tmp_path):
    uri = tracking_uri(tmp_path)
    experiment = MlflowClient(tracking_uri=uri).create_experiment("chatemg")
    assert browse_line(uri, "chatemg") == (
        f"browse the runs with: mlflow ui --backend-store-uri {uri}, then open"
        f" http://127.0.0.1:5000/#/experiments/{experiment}?workflowType=machine_learning"
    )
    hint = f"browse the runs with: mlflow ui --backend-store-uri {uri}"
    assert browse_line(uri, "absent") == hint  # nothing logged yet: no experiment to open


def test_a_progress_bar_draws_on_a_terminal_only(monkeypatch):
    monkeypatch.setattr(sys.stdout, "isatty", lambda: True)
    assert progress(True, "training") == (True, [])
    assert progress(False, "training") == (False, [])
    monkeypatch.setattr(sys.stdout, "isatty", lambda: False)
    bar, callbacks = progress(True, "training")
    assert not bar and len(callbacks) == 1


def test_off_a_terminal_a_training_is_one_log_line_and_no_frames(capsys, caplog, one_thread):
    rng = np.random.default_rng(0)
    chunks = [rng.integers(100, 300, size=(200, 8)) for _ in range(4)]
    config = TrainConfig(
        max_steps=6, batch_size=8, warmup_steps=1, val_every_steps=3, val_batches=1,
        progress_bar=True,
    )  # fmt: skip
    with caplog.at_level(logging.INFO, logger="chatemg.lightning_support"):
        train_generator(ChatEMG(preset("chatemg_tiny", block_size=32)), chunks, config, seed=0)
    (line,) = [r.getMessage() for r in caplog.records if r.name == "chatemg.lightning_support"]
    assert line.startswith("generator training finished: 6 steps") and "val_loss" in line
    assert "\r" not in capsys.readouterr().out


COMMANDS = {
    "chatemg-adapt": "chatemg.cli.adapt", "chatemg-data": "chatemg.cli.data",
    "chatemg-infer": "chatemg.cli.infer", "chatemg-models": "chatemg.cli.models",
    "chatemg-report": "chatemg.cli.report", "chatemg-export": "chatemg.cli.export",
}  # fmt: skip


def test_every_console_script_is_a_command_checked_here():
    scripts = tomllib.loads((Path(__file__).parents[1] / "pyproject.toml").read_text())
    entries = scripts["project"]["scripts"]
    assert set(entries) == {*COMMANDS, "chatemg-bench"}
    assert all(entries[prog] == f"{module}:main" for prog, module in COMMANDS.items())


def test_every_command_prints_its_version(capsys, monkeypatch):
    version = importlib.metadata.version("chatemg")
    for prog, module in COMMANDS.items():
        with pytest.raises(SystemExit) as exit_info:
            importlib.import_module(module).main(["--version"])
        assert exit_info.value.code == 0
        assert capsys.readouterr().out == f"{prog} {version}\n"
    monkeypatch.setattr(sys, "argv", ["chatemg-bench", "--version"])
    bench_main()  # answered before Hydra parses anything
    assert capsys.readouterr().out == f"chatemg-bench {version}\n"


def test_ctrl_c_is_one_line_and_exit_130(capsys, monkeypatch):
    def interrupted():
        raise KeyboardInterrupt

    assert run_command("chatemg-report", interrupted) == 130
    assert capsys.readouterr().err == "chatemg-report: interrupted\n"
    monkeypatch.setattr(sys, "argv", ["chatemg-bench"])
    monkeypatch.setattr(app, "bench", interrupted)
    with pytest.raises(SystemExit) as exit_info:
        bench_main()
    assert exit_info.value.code == 130
    assert capsys.readouterr().err == "chatemg-bench: interrupted\n"


def test_the_benchmarks_help_names_its_config_groups(capsys, monkeypatch):
    monkeypatch.setattr(sys, "argv", ["chatemg-bench", "--help"])
    with pytest.raises(SystemExit):
        bench_main()
    shown = capsys.readouterr().out
    assert "powered by Hydra" not in shown
    for group in ("classifier:", "experiment:", "generator:", "method:", "scenario:"):
        assert group in shown
    assert "experiment=public" in shown and "$CHATEMG_DATA_DIR" in shown
