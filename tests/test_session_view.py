"""chatemg-infer --plot: one PNG of a session's cues, decisions, confidence and orthosis state."""

import json

import pandas as pd
import pytest

from chatemg.cli.infer import main as infer_main
from chatemg.session.controller import Controller
from chatemg.session.stream import replay
from chatemg.session.view import session_figure, write_session_view

from builders import protocol_lda_bundle

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture
def bundle():
    return protocol_lda_bundle(Controller(0.95, 3))


def test_infer_writes_the_session_view(bundle, csv_root, tmp_path, capsys):
    bundle, _, _ = bundle
    folder = bundle.save(tmp_path / "b")
    png = tmp_path / "views" / "p01.png"
    args = [str(folder), str(csv_root / "P01" / "rec1.csv"), "--every", "4", "--plot", str(png)]
    assert infer_main([*args, "--out", str(tmp_path / "p.csv"), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out.strip())
    assert summary["plot"] == str(png) and png.read_bytes().startswith(PNG)
    assert png.stat().st_size > 20_000  # four rows drawn, not an empty canvas


def test_the_view_has_its_four_rows_and_a_live_stream_has_no_cue(bundle, tmp_path):
    bundle, envelope, labels = bundle
    rows = replay(bundle, envelope, labels, every=5).predictions
    figure = session_figure(rows, labels, "P01 rec1", reject_below=0.95)
    cue, decided, sure, hand = figure.axes[:4]
    assert [a.get_ylabel() for a in (cue, decided, sure, hand)] == [
        "cue", "decision", "confidence", "orthosis",
    ]  # fmt: skip
    assert [t.get_text() for t in decided.get_yticklabels()] == [
        "rejected", "relax", "open", "close",
    ]  # fmt: skip
    assert any(line.get_ydata()[0] == 0.95 for line in sure.get_lines())  # the threshold
    assert hand.get_xlim()[1] == pytest.approx(len(labels) / 100)
    live = rows.assign(label=-1)
    figure = session_figure(live, None, "lsl:MyoStream")
    assert "no cue" in figure.axes[0].texts[0].get_text()
    path = write_session_view(tmp_path / "live.png", figure)
    assert path.read_bytes().startswith(PNG) and isinstance(rows, pd.DataFrame)
