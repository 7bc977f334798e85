"""The kernel and discriminative-score benchmarks run end to end at a tiny size, each pair's
two ways computing the same thing, and print the machine with their JSON line."""

import json

import torch

from builders import load_benchmark


def test_the_kernels_benchmark_times_each_pair(capsys):
    threads = torch.get_num_threads()
    try:
        argv = ["--rows", "64", "--vocab", "300", "--k", "20", "--attention-rows", "32"]
        load_benchmark("kernels").main([*argv, "--positions", "5", "--repeats", "1", "--json"])
    finally:
        torch.set_num_threads(threads)  # the benchmark sets it for the whole process
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    pairs = ["kth_partition_vs_topk", "kth_threaded_vs_partition", "keep_sign_vs_mask"]
    pairs += ["sigmoid_vs_tanh", "gelu_four_ops_vs_fused", "attention_fused_vs_matmuls"]
    for pair in [*pairs, "heads_16_vs_8"]:
        assert min(result[f"{pair}_ms"]) > 0 and result[f"{pair}_ratio"] >= 0
    assert "lda_fit_s" not in result  # only with --lda
    assert result["machine"]["cores"] >= 1 and len(result["machine"]["load_average"]) == 3


def test_the_discriminative_benchmark_scores_both_forests_and_the_floor(capsys):
    argv = ["--windows", "20", "--length", "40", "--prompt", "20", "--seeds", "1", "--json"]
    load_benchmark("discriminative").main(argv)
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    for trees in ("trees_50", "trees_100"):
        assert 0 <= result[trees]["accuracy"][0] <= 1 and result[trees]["seconds"] >= 0
    assert len(result["floor"]) == 1 and result["machine"]["cpu"]
