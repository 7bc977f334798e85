"""The generation benchmark runs end to end and ends with one JSON line."""

import importlib.util
import json

import pytest
import torch

from builders import load_benchmark

ENGINE_PACKAGES = ("onnxruntime", "onnxscript")
#: Side by side with an engine too: the one quickest to make (an export of ~8 s, so with the
#: slow suite), where installed.
ENGINES = [
    pytest.param([], id="no-engine"),
    pytest.param(
        ["onnxruntime"],
        id="onnxruntime",
        marks=[
            pytest.mark.slow,
            pytest.mark.skipif(
                not all(map(importlib.util.find_spec, ENGINE_PACKAGES)),
                reason="onnxruntime needs onnxruntime and onnxscript (the onnx extra)",
            ),
        ],
    ),
]


@pytest.mark.parametrize("engines", ENGINES)
def test_benchmark_prints_its_json_last(capsys, engines):
    module = load_benchmark("generation")
    argv = ["--model", "chatemg_tiny", "--batch", "2", "--prompt", "6", "--length", "14"]
    argv += ["--prompts", "2", "--completions", "3", "--naive-prompts", "2"]
    argv += ["--engines", *engines]
    threads = torch.get_num_threads()
    try:
        module.main([*argv, "--repeats", "1", "--threads", "1", "--weight-std", "0.3", "--json"])
    finally:
        torch.set_num_threads(threads)  # the benchmark sets it for the whole process
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    expected = {"windows_per_s", "roofline_windows_per_s", "efficiency", "speedup"}
    assert expected | {"windows_per_s_batch", "efficiency_batch", "naive_windows_per_s"} <= set(
        result
    )
    assert result["model"] == "chatemg_tiny" and result["batch"] == 2
    assert result["grouping"] == "2 prompts x 3 completions"
    assert result["read_bandwidth_GBps"] > 0 and result["matmul_GFLOPps"] > 0
    # sharing the prompt's keys and values moves fewer bytes per window than one completion each
    assert result["bytes_per_window"] < result["bytes_per_window_batch"]
    assert result["max_abs_logit_diff"] <= 1e-4 and result["samples_identical"]
    assert result["max_abs_logit"] > 1.0
    assert set(result["engines"]) == set(engines)
    for engine in result["engines"].values():
        assert engine["max_abs_logit_diff"] <= 1e-4 and engine["samples_identical"]
        assert engine["windows_per_s"] > 0 and engine["compile_seconds"] is not None


#: A joint draw's run: the tiny model, a few short windows.
SMALL = ["--model", "chatemg_tiny", "--batch", "2", "--prompt", "6", "--length", "10"]
SMALL += ["--prompts", "2", "--completions", "2", "--naive-prompts", "1"]


def last_json(capsys, module, argv: list[str]) -> dict:
    """The benchmark's last JSON line for ``argv``, run once a round on one thread (the
    thread count restored: the benchmark sets it for the whole process)."""
    threads = torch.get_num_threads()
    try:
        module.main([*argv, "--repeats", "1", "--threads", "1", "--json"])
    finally:
        torch.set_num_threads(threads)
    return json.loads(capsys.readouterr().out.strip().splitlines()[-1])


def test_the_joint_draw_is_timed_against_its_own_oracle(capsys):
    module = load_benchmark("generation")
    argv = [*SMALL, "--joint"]
    result = last_json(capsys, module, [*argv, "--weight-std", "0.3"])
    assert result["joint_channels"] is True and set(result["engines"]) == {"off"}
    assert result["max_abs_logit_diff"] <= 1e-4 and result["samples_identical"]
    assert result["windows_per_s"] > 0 and result["plain_windows_per_s"] > 0  # same rounds
    assert result["joint_over_plain"] > 0
    with pytest.raises(SystemExit):
        module.main([*argv, "--compile", "inductor"])


def test_the_coupled_draw_is_timed_beside_the_plain_draw_and_matches_its_oracle(capsys):
    module = load_benchmark("generation")
    argv = [*SMALL, "--coupled"]
    result = last_json(capsys, module, [*argv, "--engines", "off"])
    assert result["coupled"] is True and result["joint_channels"] is False
    assert result["samples_identical"] and result["engines"]["off"]["samples_identical"]
    assert result["plain_windows_per_s"] > 0 and result["joint_over_plain"] > 0
    with pytest.raises(SystemExit):
        module.main([*argv, "--joint"])
