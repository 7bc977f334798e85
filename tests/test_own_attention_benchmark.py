"""The own-position attention benchmark's three layouts compute the same attention."""

import json

import torch

from builders import load_benchmark


def test_every_layout_gives_the_rows_layouts_attention(capsys):
    module = load_benchmark("own_attention")
    threads = torch.get_num_threads()
    try:
        argv = ["--heads", "64", "--positions", "7", "--repeats", "1", "--compile", "off"]
        module.main([*argv, "--json"])
    finally:
        torch.set_num_threads(threads)  # the benchmark sets it for the whole process
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    for layout in ("rows", "heads_inner", "blocked"):
        assert result[f"{layout}_ms"] > 0
        assert result[f"{layout}_max_abs_diff"] <= 1e-5
    assert result["read_bandwidth_GBps"] > 0 and result["positions"] == 7
