"""chatemg-report: tables and figures rebuilt from MLflow, statistics recomputed, bad input.

The smoke sweep (run once per session) checks the whole path from a real benchmark; small
hand-made tracking stores check the statistics and every bad input quickly.
"""

import contextlib
import dataclasses
import json
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from mlflow.artifacts import download_artifacts
from mlflow.tracking import MlflowClient
from omegaconf import OmegaConf
from scipy import stats

from chatemg.bench.callbacks import SWEEP_ENV
from chatemg.bench.cell import CellResult
from chatemg.bench.job import method_class
from chatemg.bench.naming import job_name
from chatemg.bench.results import log_result
from chatemg.bench.spec import CellSpec
from chatemg.bench.tags import job_tags
from chatemg.cli.report import main as report_main
from chatemg.generators.scoring.discriminative import Discrimination
from chatemg.report import build
from chatemg.report.formatting import format_p
from chatemg.report.sweep import variants
from chatemg.synthesis import DiscriminativeQuality, Quality
from chatemg.tracking import CONTROLS, DISCRIMINATIVE_METRICS, QUALITY_METRICS, job_run

from builders import composed, tracking_uri

# a drawn figure's palette PNG is larger than an empty axes' (~3.8 KB at the same size)
DRAWN_PNG_BYTES = 5_000


@pytest.fixture
def store(tmp_path):
    return tracking_uri(tmp_path)


def generator_quality(
    metrics: dict[str, float],
) -> tuple[dict[str, list[Quality]], dict[str, DiscriminativeQuality]]:
    """``{"nll/open": 2.0, "discriminative_accuracy/open": 0.7, ...}`` (per-intent metrics a job
    logs) as the cell's results: its quality and its discriminative scores per intent."""
    field_of = {metric: name for name, metric in QUALITY_METRICS.items()}
    by_intent: dict[str, dict[str, float]] = {}
    scored: dict[str, dict[str, float]] = {}
    for key, value in metrics.items():
        metric, intent = key.rsplit("/", 1)
        if metric in DISCRIMINATIVE_METRICS:
            scored.setdefault(intent, {})[metric] = value
        else:
            by_intent.setdefault(intent, {})[field_of[metric]] = value
    names = [f.name for f in dataclasses.fields(Quality) if f.name != "n_windows"]
    quality = {
        intent: [Quality(**{n: values.get(n, float("nan")) for n in names}, n_windows=10)]
        for intent, values in by_intent.items()
    }
    return quality, {intent: discrimination(values) for intent, values in scored.items()}


def discrimination(values: dict[str, float]) -> DiscriminativeQuality:
    """The scores behind ``{"discriminative_accuracy": 0.7, ...}`` (NaN where not given)."""
    (accuracy, low, high, floor, persistence, walk) = (
        values.get(name, np.nan) for name in DISCRIMINATIVE_METRICS
    )
    return DiscriminativeQuality(
        Discrimination(accuracy, low, high, 20),
        *(Discrimination(value, np.nan, np.nan, 20) for value in (floor, persistence, walk)),
    )


@pytest.fixture
def log_run(store, tmp_path, monkeypatch):
    """Log a run with the app's own code (its name, tags, metrics and results table) from
    chosen per-recording accuracies, so a drift between app and report fails these tests."""

    def log(
        sweep_id: str, *, method: str, classifier: str, accuracies: dict[str, list[float]],
        generator: str = "chatemg", scenario: str = "condition", dataset: str = "simulated",
        status: str = "FINISHED", results: bool = True, overrides: tuple[str, ...] = (),
        metrics: dict[str, float] | None = None,
        pure: dict[str, list[float]] | None = None,
        balanced: dict[str, list[float]] | None = None,
    ) -> str:  # fmt: skip
        monkeypatch.setenv(SWEEP_ENV, sweep_id)
        chosen = [f"method={method}", f"classifier={classifier}", f"scenario={scenario}"]
        chosen += [f"data={dataset}", *overrides]
        chosen += [f"generator={generator}"] if method == "synthetic" else []
        cfg = composed("experiment=single", *chosen)  # once per process: 75 runs, 41 configs
        choices = cfg.hydra.runtime.choices
        name = job_name(cfg, choices)
        per_intent = {k: v for k, v in (metrics or {}).items() if "/" in k}
        controls = {k: v for k, v in (metrics or {}).items() if k in CONTROLS}
        rows = [
            {"subject": s, "recording": f"{s}/r{i}", "accuracy": a}
            | {"accuracy_pure": pure[s][i] if pure else float("nan")}  # as run_cell writes it
            | ({"balanced_accuracy": balanced[s][i]} if balanced else {})
            | controls  # the same on every recording, so the subjects' mean is the number
            for s, values in accuracies.items()
            for i, a in enumerate(values)
        ]
        quality, scored = generator_quality(per_intent)
        result = CellResult(pd.DataFrame(rows), quality, scored)
        with (
            contextlib.suppress(RuntimeError),
            job_run(store, "chatemg", name, job_tags(cfg, choices, chosen)) as run,
        ):
            run.log_params(logged_params(cfg))
            if results:
                log_result(run, result, CellSpec(method_class(cfg)), name)
            if status != "FINISHED":
                raise RuntimeError("the job failed")
        return run.run_id

    return log


def logged_params(cfg) -> dict[str, str]:
    """The params of a job's config the report reads, named as the app logs them (its
    flattened config): the seed, and the generator's network where it has one."""
    weights = OmegaConf.select(cfg, "generator.model._target_")
    params = {"seed": str(cfg.seed), "window.single_intent": str(cfg.window.single_intent)}
    return params | ({"generator.model._target_": weights} if weights else {})


SELF = {"A": [0.5, 0.6], "B": [0.55, 0.7]}
SYNTHETIC = {"A": [0.8, 0.9], "B": [0.75, 0.95]}


#: Six subjects, two recordings each: enough subjects for one-sided tests that can reject
#: (1 / 2**6 = 0.016), whose gains differ from subject to subject.
SELF6 = {
    "A": [0.5, 0.6], "B": [0.55, 0.7], "C": [0.6, 0.62], "D": [0.7, 0.66], "E": [0.4, 0.5],
    "F": [0.65, 0.75],
}  # fmt: skip
GAINS6 = {
    "A": [0.3, 0.3], "B": [0.2, 0.25], "C": [0.1, 0.0], "D": [0.05, 0.15], "E": [0.2, 0.1],
    "F": [0.0, 0.02],
}  # fmt: skip


def shifted(accuracies: dict[str, list[float]], by: dict[str, list[float]], rename: str = ""):
    """Per-recording accuracies plus per-recording gains (subjects renamed ``<rename><s>``)."""
    return {
        rename + s: [a + g for a, g in zip(values, by[s], strict=True)]
        for s, values in accuracies.items()
    }


def renamed(accuracies: dict[str, list[float]], prefix: str) -> dict[str, list[float]]:
    return {prefix + s: values for s, values in accuracies.items()}


def subject_differences(synthetic: dict, baseline: dict) -> np.ndarray:
    return np.array([np.mean(synthetic[s]) - np.mean(baseline[s]) for s in sorted(baseline)])


def brute_force_hodges_lehmann(d: np.ndarray) -> float:
    return float(np.median([(a + b) / 2 for i, a in enumerate(d) for b in d[i:]]))


def test_p_values_and_subject_means_are_recomputed_from_the_runs(log_run, store, tmp_path):
    uri = store
    synthetic = shifted(SELF6, GAINS6)
    log_run("s1", method="self", classifier="lda", accuracies=SELF6)
    log_run(
        "s1", method="synthetic", generator="chatemg",
        classifier="lda", accuracies=synthetic,
    )  # fmt: skip
    assert report_main(["--tracking-uri", uri, "--out", str(tmp_path / "r")]) == 0
    numbers = json.loads((tmp_path / "r" / "report.json").read_text())
    (table,) = numbers["tables"]
    by_method = {row["method"]: row for row in table["rows"]}
    pooled_self = [a for values in SELF6.values() for a in values]
    pooled_synthetic = [a for values in synthetic.values() for a in values]
    expected = stats.ranksums(pooled_synthetic, pooled_self, alternative="greater").pvalue
    (comparison,) = by_method["Self"]["comparisons"].values()
    assert list(by_method["Self"]["comparisons"]) == ["ChatEMG"]
    assert comparison["p_ranksum"] == pytest.approx(expected, rel=1e-12)
    # the subject is the unit: six subjects' mean gains, all positive -> exact p 1/64 that it
    # helps, 1 that it hurts; the one primary comparison of the table is its own Holm family,
    # read two-sided (2/64)
    d = subject_differences(synthetic, SELF6)
    assert (comparison["n_subjects"], comparison["n_recordings"]) == (6, 12)
    assert comparison["primary"] is True
    assert comparison["p_signed_rank"] == pytest.approx(1 / 64)
    assert comparison["p_signed_rank_less"] == pytest.approx(1.0)
    assert comparison["p_two_sided"] == comparison["p_holm"] == pytest.approx(2 / 64)
    assert comparison["verdict"] == "helps"
    assert comparison["margin"] == 0.02 and comparison["p_equivalence"] > 0.5  # gains of 10 pp
    assert comparison["p_floor"] == pytest.approx(1 / 64)
    assert comparison["estimate"] == pytest.approx(brute_force_hodges_lehmann(d))
    assert comparison["mean_difference"] == pytest.approx(d.mean())
    assert comparison["effect_size"] == pytest.approx(d.mean() / d.std(ddof=1))
    walsh = np.sort([(a + b) / 2 for i, a in enumerate(d) for b in d[i:]])
    # n = 6: P(T+ <= 0) = 1/64 <= 0.025 < P(T+ <= 1) = 2/64, so the extreme Walsh averages
    assert (comparison["ci_low"], comparison["ci_high"]) == pytest.approx((walsh[0], walsh[-1]))
    assert comparison["ci_level"] == pytest.approx(1 - 2 / 64)
    assert numbers["interval_method"].startswith("Hodges-Lehmann, exact signed-rank 95 %")
    assert by_method["ChatEMG"]["comparisons"] == {}
    assert "seeds" in by_method["ChatEMG"] and "seeds" not in by_method["Self"]
    assert by_method["ChatEMG"]["seeds"] == 1 and by_method["ChatEMG"]["seed_spread"] is None
    assert by_method["Self"]["subject_mean"]["B"] == pytest.approx(0.625)
    assert by_method["Self"]["recordings"] == pytest.approx(
        {f"{s}/r{i}": a for s, values in SELF6.items() for i, a in enumerate(values)}
    )  # every scored recording's own number
    means = [np.mean(v) for v in SELF6.values()]
    assert by_method["Self"]["subject_spread"] == pytest.approx(np.std(means, ddof=1))
    assert table["protocol"] == "all_windows"
    assert table["primary_family"] == {
        "members": 1, "n_subjects": 6, "holm_floor": 2 / 64, "tested": True,
        "equivalence_floor": 1 / 64, "equivalence_tested": True,
    }  # fmt: skip
    # one table pools nothing: its comparisons are the table's, report.json repeats none
    assert numbers["combined"] == []
    markdown = (tmp_path / "r" / "report.md").read_text()
    assert "SIMULATED" in markdown.splitlines()[0]
    row = "| LDA | Self | 55.0 | 62.5 | 61.0 | 68.0 | 45.0 | 70.0 | 60.2 | – |"
    assert row in markdown  # no balanced accuracy logged: its column says so
    interval = f"[{100 * walsh[0]:+.1f}, {100 * walsh[-1]:+.1f}]"
    assert (
        f"| LDA | ChatEMG | Self | primary | 6 (12) |"
        f" {100 * brute_force_hodges_lehmann(d):+.1f} {interval} | {format_p(1 / 64)} | 1 |"
        f" **{format_p(2 / 64)}** |"
    ) in markdown
    assert "| adapted to: condition on simulated | 6 subjects, 12 recordings |" in markdown
    assert "smallest attainable two-sided p at this n 0.031" in " ".join(markdown.split())
    # one table pools nothing: no forest, the headline figure draws its comparison
    assert not (tmp_path / "r" / "figures" / "forest.png").exists()
    assert "no forest plot is drawn" in " ".join(markdown.split())


def test_holm_runs_over_the_primary_family_and_stouffer_over_disjoint_scenarios(
    log_run, store, tmp_path
):
    from chatemg.stats import holm, signed_rank_greater, signed_rank_mid_p, stouffer

    uri = store
    balanced = shifted(SELF6, {s: [0.02, -0.01] for s in SELF6})
    finetune = shifted(SELF6, {s: [0.1, -0.12] for s in SELF6})
    jitter = shifted(SELF6, {s: [0.05, -0.02] for s in SELF6})
    synthetic = shifted(SELF6, GAINS6)
    for scenario, prefix in (("condition", ""), ("session", "x")):  # disjoint recordings
        for method, generator, accuracies in (
            ("self", "none", SELF6), ("self_balanced", "none", balanced),
            ("finetune", "none", finetune), ("synthetic", "chatemg", synthetic),
            ("synthetic", "jitter", jitter),
        ):  # fmt: skip
            log_run("s1", method=method, classifier="lda", generator=generator,
                accuracies=renamed(accuracies, prefix), scenario=scenario,
            )  # fmt: skip
    assert report_main(["--tracking-uri", uri, "--out", str(tmp_path / "r")]) == 0
    numbers = json.loads((tmp_path / "r" / "report.json").read_text())
    assert [t["scenario"] for t in numbers["tables"]] == ["condition", "session"]
    table = numbers["tables"][0]
    assert [r["method"] for r in table["rows"]] == [
        "Self", "Self (balanced)", "Fine-tune", "ChatEMG", "Jitter",
    ]  # fmt: skip
    found = {
        (name, row["method"]): c for row in table["rows"] for name, c in row["comparisons"].items()
    }
    assert len(found) == 7  # ChatEMG and Jitter over the three baselines, ChatEMG - Jitter
    assert ("ChatEMG", "Jitter") in found and ("Jitter", "ChatEMG") not in found
    primary = {k: c for k, c in found.items() if c["primary"]}
    assert sorted(primary) == [
        ("ChatEMG", "Fine-tune"), ("ChatEMG", "Self"), ("ChatEMG", "Self (balanced)"),
    ]  # fmt: skip
    # 3 two-sided tests over 6 subjects reach at best 3 x 2/64 = 0.094: helps / hurts cannot
    # be decided, equivalence (3 x 1/64 = 0.047) could, so by the symmetric rule the rows read
    # not testable (issue 47: no "equivalent" where "hurts" is out of reach)
    family = table["primary_family"]
    assert (family["members"], family["tested"], family["equivalence_tested"]) == (3, False, True)
    assert family["holm_floor"] == pytest.approx(6 / 64)
    assert family["equivalence_floor"] == pytest.approx(3 / 64)
    assert all(c["p_holm"] is None and c["p_signed_rank"] is None for c in primary.values())
    raw = np.array([c["p_equivalence"] for c in primary.values()])
    np.testing.assert_allclose([c["p_equivalence_holm"] for c in primary.values()], holm(raw))
    assert {c["verdict"] for c in primary.values()} == {"not testable"}
    for key, c in found.items():
        if key not in primary:  # secondary: unadjusted p, no Holm, not in the family
            assert c["p_holm"] is None and 0 < c["p_signed_rank"] <= 1, key
    d = subject_differences(jitter, SELF6)
    assert found[("Jitter", "Self")]["p_signed_rank"] == pytest.approx(signed_rank_greater(d))
    (combined,) = (
        c for c in numbers["combined"] if (c["synthetic"], c["baseline"]) == ("ChatEMG", "Self")
    )
    assert combined["tables"] == ["condition/simulated", "session/simulated"]
    d = subject_differences(synthetic, SELF6)
    mid = signed_rank_mid_p(d)  # the same differences in both scenarios
    assert combined["p_stouffer"] == pytest.approx(stouffer(np.array([mid, mid]), np.array([6, 6])))
    assert combined["p_two_sided"] == pytest.approx(2 * combined["p_stouffer"])
    assert combined["n_subjects"] == 12 and combined["k"] == 2
    family = [c for c in numbers["combined"] if c["primary"] and c["metric"] == "accuracy"]
    assert len(family) == 3
    np.testing.assert_allclose(
        [c["p_holm"] for c in family], holm(np.array([c["p_two_sided"] for c in family]))
    )
    assert combined["verdict"] == "helps"
    assert all(c["p_holm"] is None for c in numbers["combined"] if not c["primary"])
    assert (tmp_path / "r" / "figures" / "forest.png").stat().st_size > DRAWN_PNG_BYTES  # pooled


def test_tables_sharing_recordings_are_not_combined(log_run, store, tmp_path):
    """The Myo condition and subject scenarios score the same intent-inferral recordings:
    found from the recording ids, the second table is left out of every combination."""
    synthetic = shifted(SELF6, GAINS6)
    for scenario in ("condition", "subject"):
        for method, accuracies in (("self", SELF6), ("synthetic", synthetic)):
            log_run("s1", method=method, classifier="lda", accuracies=accuracies,
                scenario=scenario,
            )  # fmt: skip
    out = tmp_path / "r"
    assert report_main(["--tracking-uri", store, "--out", str(out)]) == 0
    numbers = json.loads((out / "report.json").read_text())
    assert len(numbers["tables"]) == 2
    for combined in numbers["combined"]:
        assert combined["tables"] == ["condition/simulated"]
        assert combined["not_combined"] == {
            "subject/simulated": "shares 12 recordings with condition/simulated"
        }
        assert combined["n_subjects"] == 6  # no recording counted twice
    markdown = (out / "report.md").read_text()
    assert "Combined: condition/simulated. Not combined: subject/simulated (shares 12" in markdown


def test_a_cell_averages_its_generator_seeds_and_shows_their_spread(log_run, store, tmp_path):
    seeds = {seed: shifted(SELF6, {s: [0.1 * seed, 0.05] for s in SELF6}) for seed in range(3)}
    log_run("s1", method="self", classifier="lda", accuracies=SELF6)
    log_run("s1", method="synthetic", generator="jitter", classifier="lda", accuracies=SELF6)
    for seed, accuracies in seeds.items():
        log_run(
            "s1", method="synthetic", generator="chatemg", classifier="lda",
            accuracies=accuracies, overrides=(f"seed={seed}",),
        )  # fmt: skip
    out = tmp_path / "r"
    assert report_main(["--tracking-uri", store, "--out", str(out)]) == 0
    (table,) = json.loads((out / "report.json").read_text())["tables"]
    by_method = {row["method"]: row for row in table["rows"]}
    chatemg = by_method["ChatEMG"]
    assert chatemg["seeds"] == 3 and len(chatemg["run_ids"]) == 3
    assert by_method["Jitter"]["seeds"] == 1  # its draws are seeded too: a synthetic row counts
    assert "seeds" not in by_method["Self"]
    averages = [np.mean([np.mean(v) for v in a.values()]) for a in seeds.values()]
    assert chatemg["average"] == pytest.approx(np.mean(averages))
    assert chatemg["seed_spread"] == pytest.approx(np.std(averages, ddof=1))
    assert chatemg["subject_mean"]["A"] == pytest.approx(
        np.mean([np.mean(seeds[k]["A"]) for k in seeds])
    )
    comparison = by_method["Self"]["comparisons"]["ChatEMG"]
    assert (comparison["n_subjects"], comparison["n_recordings"]) == (6, 12)  # seeds averaged
    markdown = (out / "report.md").read_text()
    assert "| Average | Balanced | SD seeds |" in markdown
    assert f"| {100 * chatemg['seed_spread']:.1f} |" in markdown


def test_a_report_over_its_budget_leaves_the_comparisons_to_the_appendix(
    log_run, store, tmp_path, monkeypatch
):
    for method, accuracies in (("self", SELF), ("synthetic", SYNTHETIC)):
        log_run("s1", method=method, classifier="lda", accuracies=accuracies,
            generator="chatemg" if method == "synthetic" else "none")  # fmt: skip
    comparisons = "| Classifier | Synthetic | Baseline |"
    out = tmp_path / "r"
    assert report_main(["--tracking-uri", store, "--out", str(out)]) == 0
    assert comparisons in (out / "report.md").read_text()
    monkeypatch.setattr(build, "REPORT_MD_BUDGET", 1000)
    assert report_main(["--tracking-uri", store, "--out", str(out)]) == 0
    markdown = (out / "report.md").read_text()
    assert comparisons not in markdown and "| Classifier | Method |" in markdown
    assert "paired comparisons are in [appendix.md]" in " ".join(markdown.split())
    assert comparisons in (out / "appendix.md").read_text()


def test_over_budget_the_combined_table_goes_to_the_appendix_and_its_forest_stays():
    from pathlib import Path

    from chatemg.report.combined import COMBINED_IN_APPENDIX, combined_pointer
    from chatemg.report.document import Heading, Image, Paragraph, Table

    heading, forest = Heading("Comparisons combined"), Image(Path("figures/forest.png"), "f")
    section = [heading, Table(["a"], [["1"]], "caption"), Paragraph("note"), forest]
    assert combined_pointer(section) == [heading, Paragraph(COMBINED_IN_APPENDIX), forest]
    assert combined_pointer([]) == []


def test_pure_accuracy_gets_tables_and_comparisons_of_its_own(log_run, store, tmp_path):
    uri = store
    self_pure = {"A": [0.7, 0.8], "B": [0.75, 0.9]}
    synthetic_pure = {"A": [0.9, 0.95], "B": [0.7, 1.0]}
    for method, accuracies, pure in (
        ("self", SELF, self_pure),
        ("synthetic", SYNTHETIC, synthetic_pure),
    ):
        log_run("s1", method=method, classifier="lda",
            generator="chatemg" if method == "synthetic" else "none", accuracies=accuracies,
            pure=pure,
        )  # fmt: skip
    out = tmp_path / "r"
    assert report_main(["--tracking-uri", uri, "--out", str(out)]) == 0
    numbers = json.loads((out / "report.json").read_text())
    assert [t["metric"] for t in numbers["tables"]] == ["accuracy", "accuracy_pure"]
    pure_table = numbers["tables"][1]
    by_method = {row["method"]: row for row in pure_table["rows"]}
    assert by_method["Self"]["subject_mean"] == pytest.approx({"A": 0.75, "B": 0.825})
    (comparison,) = by_method["Self"]["comparisons"].values()
    # per subject: A gains 0.175, B 0.025; Walsh averages 0.175, 0.1, 0.025 -> shift 0.1.
    # Two subjects cannot reject (smallest p 1/4): no test is run, the estimate stays
    assert comparison["estimate"] == comparison["mean_difference"] == pytest.approx(0.1)
    assert comparison["p_signed_rank"] is None and comparison["p_holm"] is None
    assert comparison["p_floor"] == pytest.approx(1 / 4)
    assert pure_table["primary_family"]["tested"] is False
    assert numbers["combined"] == []  # one table per metric pools nothing
    for name in ("tables/condition.tex", "tables/condition-pure.tex", "figures/accuracy-pure.png"):
        assert (out / name).is_file(), name
    assert "single-intent query windows" in (out / "report.md").read_text()  # its figure
    assert "| LDA | ChatEMG | Self | primary | 2 (4) |" in (out / "appendix.md").read_text()


def test_simulated_and_real_runs_never_share_a_table(log_run, store, tmp_path):
    uri = store
    for dataset in ("simulated", "myoarmband"):
        log_run(
            "s1", method="self", classifier="rf",
            accuracies=SELF, dataset=dataset,
        )  # fmt: skip
    assert report_main(["--tracking-uri", uri, "--out", str(tmp_path / "r")]) == 0
    numbers = json.loads((tmp_path / "r" / "report.json").read_text())
    assert [(t["dataset"], t["simulated"]) for t in numbers["tables"]] == [
        ("myoarmband", False),
        ("simulated", True),
    ]
    assert "simulated and real" in numbers["title"]
    tables = sorted(p.name for p in (tmp_path / "r" / "tables").iterdir())
    assert tables == ["condition-myoarmband.tex", "condition-simulated.tex"]


def test_where_a_run_was_logged_makes_no_variant():
    """A multirun that joined a sweep from another folder (``tracking.uri``, a report folder,
    a launcher setting) ran the same cells: one table, not two."""
    joined = [
        '["+cell=self", "tracking.uri=sqlite:////elsewhere/m.db", "hydra.launcher.n_jobs=1"]',
        '["+cell=synthetic_chatemg", "seed=1"]',
        '["+cell=self", "report.out=r"]',
    ]
    assert variants(joined) == ["", "", ""]
    assert variants(['["temperature=0.8"]', '["temperature=1.0"]']) == [
        "temperature=0.8",
        "temperature=1.0",
    ]


def test_an_override_that_goes_with_the_data_makes_no_variant():
    """A CIIL half joined with ``scenario.query=same_recording`` beside a Myo half without it:
    the override never varies within one table's data, so it splits none; within one it does."""
    runs = ['["+cell=self"]', '["+cell=self", "scenario.query=same_recording"]']
    assert variants(runs, ["condition/myoarmband", "session/ciil"]) == ["", ""]
    assert variants(runs, ["session/ciil", "session/ciil"]) == [
        "scenario.query=default",
        "scenario.query=same_recording",
    ]
    assert variants(runs) == ["scenario.query=default", "scenario.query=same_recording"]


def test_a_joined_commands_tracking_path_stays_out_of_the_report():
    from chatemg.report.build import _portable

    joined = "chatemg-bench experiment=public +cell=self tracking.uri=sqlite:////tmp/x/m.db seed=0"
    assert _portable(joined) == (
        "chatemg-bench experiment=public +cell=self tracking.uri=<the tracking URI> seed=0"
    )


def test_runs_differing_in_other_overrides_get_tables_of_their_own(log_run, store, tmp_path):
    uri = store
    for seconds in ("1.3", "null"):
        for method in ("self", "synthetic"):
            log_run(
                "s1", method=method, classifier="lda",
                generator="jitter" if method == "synthetic" else "none", accuracies=SELF,
                overrides=(f"scenario.support_seconds={seconds}", "seed=3"),
            )  # fmt: skip
    assert report_main(["--tracking-uri", uri, "--out", str(tmp_path / "r")]) == 0
    numbers = json.loads((tmp_path / "r" / "report.json").read_text())
    assert [t["variant"] for t in numbers["tables"]] == [
        "scenario.support_seconds=1.3",
        "scenario.support_seconds=null",
    ]
    assert all(len(t["rows"]) == 2 for t in numbers["tables"])
    tables = sorted(p.name for p in (tmp_path / "r" / "tables").iterdir())
    assert tables == [
        "condition-simulated-support_seconds-1.3.tex",
        "condition-simulated-support_seconds-null.tex",
    ]


def test_the_latest_sweep_is_the_default(log_run, store, tmp_path):
    uri = store
    log_run("old", method="self", classifier="lda", accuracies=SELF)
    log_run("new", method="self", classifier="rf", accuracies=SELF)
    assert report_main(["--tracking-uri", uri, "--out", str(tmp_path / "r")]) == 0
    assert json.loads((tmp_path / "r" / "report.json").read_text())["sweep_id"] == "new"


@pytest.mark.parametrize(
    ("args", "finished", "results", "message"),
    [
        (["--experiment", "nope"], True, True, "experiment 'nope' does not exist"),
        (["--sweep-id", "nope"], True, True, "has no sweep 'nope'"),
        ([], False, True, "has no FINISHED run"),
        ([], True, False, "has no readable results/recordings.csv"),
    ],
    ids=["unknown-experiment", "unknown-sweep", "no-finished-run", "no-results"],
)
def test_bad_input_is_one_line_exit_2_and_keeps_the_old_report(
    log_run, store, tmp_path, capsys, args, finished, results, message
):
    uri = store
    log_run(
        "s1", method="self", classifier="lda", accuracies=SELF,
        status="FINISHED" if finished else "FAILED", results=results,
    )  # fmt: skip
    out = tmp_path / "r"
    out.mkdir()
    (out / "report.md").write_text("the previous report\n")
    capsys.readouterr()  # what logging the runs printed (MLflow creating its database)
    assert report_main(["--tracking-uri", uri, "--out", str(out), *args]) == 2
    error = capsys.readouterr().err.strip()
    assert error.startswith("chatemg-report: error:") and message in error
    assert len(error.splitlines()) == 1
    assert (out / "report.md").read_text() == "the previous report\n"
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".r.")) == []


def _markdown_rows(markdown: str, header_start: str) -> list[list[str]]:
    lines = markdown.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith(header_start))
    rows = []
    for line in lines[start + 2 :]:
        if not line.startswith("|"):
            break
        rows.append([cell.strip().strip("*") for cell in line.strip("|").split("|")])
    return rows


def test_report_of_the_smoke_sweep(smoke_sweep):
    folder, result = smoke_sweep
    assert result.returncode == 0, result.stderr[-3000:]
    uri = f"sqlite:///{folder}/m.db"
    out = folder / "report"
    assert report_main(["--tracking-uri", uri, "--out", str(out)]) == 0
    for name in ("report.md", "report.json", "tables/condition.tex"):
        assert (out / name).is_file(), name
    for stem in ("accuracy", "quality"):
        assert (out / "figures" / f"{stem}.png").stat().st_size > DRAWN_PNG_BYTES
    assert not list(out.rglob("*.html")) and not list(out.rglob("*.pdf"))
    markdown = (out / "report.md").read_text()
    rows = _markdown_rows(markdown, "| Classifier | Method |")
    assert len(rows) == 16 and len({(r[0], r[1]) for r in rows}) == 16
    for row in rows:  # ..., S3, Average, Balanced
        assert 0 <= float(row[-2]) <= 100 and 0 <= float(row[-1]) <= 100
    # the first screen: findings, the headline (3 subjects: no family can reject), its figure
    first = markdown.splitlines()[:40]
    assert "## Findings" in first and "![" in "\n".join(first)
    headline = _markdown_rows(markdown, "| Data | Scenario | Classifier |")
    assert [r[2] for r in headline] == ["LDA", "LDA (features)", "RF", "Transformer"]
    assert {r[8] for r in headline} == {r[10] for r in headline} == {"not testable"}
    assert max(len(line) for line in markdown.splitlines()) <= 400
    summary = json.loads((out / "report.json").read_text())["summary"]
    assert [(e["classifier"], e["verdict"]) for e in summary] == [
        ("lda", "not testable"), ("lda_features", "not testable"), ("rf", "not testable"),
        ("transformer", "not testable"),
    ]  # fmt: skip
    assert all(e["balanced_accuracy"]["verdict"] == "not testable" for e in summary)
    assert (out / "figures" / "headline.png").stat().st_size > DRAWN_PNG_BYTES
    assert (out / "tables" / "condition-pure.tex").is_file()  # accuracy_pure has its table
    assert (out / "tables" / "condition-balanced.tex").is_file()
    assert not (out / "figures" / "forest.png").exists()  # one scenario: nothing pooled
    assert "\\toprule" in (out / "tables" / "condition.tex").read_text()

    # the multirun wrote the same report itself when it ended
    (sweep_folder,) = (folder / "reports").iterdir()
    assert (sweep_folder / "report.md").is_file()
    assert f"report: {(sweep_folder / 'report.md').resolve()}" in result.stdout


def test_smoke_report_numbers_match_the_runs(smoke_sweep, tmp_path):
    folder, result = smoke_sweep
    assert result.returncode == 0, result.stderr[-3000:]
    uri = f"sqlite:///{folder}/m.db"
    assert report_main(["--tracking-uri", uri, "--out", str(tmp_path / "r")]) == 0
    tables = json.loads((tmp_path / "r" / "report.json").read_text())["tables"]
    assert [t["metric"] for t in tables] == [
        "accuracy", "accuracy_pure", "balanced_accuracy", "balanced_accuracy_pure",
    ]  # fmt: skip
    table = tables[0]
    client = MlflowClient(tracking_uri=uri)

    def accuracies(run_id: str) -> pd.DataFrame:
        path = download_artifacts(
            run_id=run_id, artifact_path="results/recordings.csv", dst_path=str(tmp_path),
            tracking_uri=uri,
        )  # fmt: skip
        return pd.read_csv(path, dtype={"subject": str})

    rows = table["rows"]
    synthetic = {r["classifier"]: r for r in rows if r["method"] == "ChatEMG (tiny)"}
    checked = 0
    for row in rows:
        metrics = client.get_run(row["run_id"]).data.metrics
        for subject, mean in row["subject_mean"].items():
            assert mean == pytest.approx(metrics[f"accuracy/{subject}"], abs=1e-12)
        for name, comparison in row["comparisons"].items():
            assert name == "ChatEMG (tiny)"
            mine = accuracies(row["run_id"]).set_index(["fold", "recording"])["accuracy"]
            theirs = accuracies(synthetic[row["classifier"]]["run_id"])
            theirs = theirs.set_index(["fold", "recording"])["accuracy"]
            expected = stats.ranksums(theirs, mine, alternative="greater").pvalue
            assert comparison["p_ranksum"] == pytest.approx(expected, rel=1e-12)
            difference = (theirs - mine).dropna()
            assert comparison["n_recordings"] == len(difference) == len(mine)
            # the subject is the unit: each subject's paired recordings averaged first
            subject = accuracies(row["run_id"]).set_index(["fold", "recording"])["subject"]
            per_subject = difference.groupby(subject).mean()
            assert comparison["n_subjects"] == len(per_subject)
            assert comparison["mean_difference"] == pytest.approx(per_subject.mean(), abs=1e-12)
            assert comparison["ci_low"] <= comparison["estimate"] <= comparison["ci_high"]
            # primary (ChatEMG at any size), but 3 subjects cannot reject: no Holm value
            assert comparison["primary"] is True and comparison["p_holm"] is None
            assert comparison["verdict"] == "not testable"
            assert comparison["p_floor"] == pytest.approx(2.0 ** -len(per_subject))
            checked += 1
    assert checked == 12  # Self, Self (balanced) and Fine-tune for each of the 4 classifiers
    assert np.isfinite([r["average"] for r in rows]).all()
    assert re.search(r"sweep id\s+: \S+", (tmp_path / "r" / "report.md").read_text())


def test_an_ablation_sweep_reports_each_knob_against_the_control(log_run, store, tmp_path):
    uri = store
    unbalanced = {"A": [0.5, 0.55], "B": [0.6, 0.6]}
    runs = [("reference", "self_balanced", "self_balanced", SELF)]
    runs.append(("reference", "self", "self", unbalanced))
    runs.append(("temperature", "1.0", "synthetic", SYNTHETIC))
    runs.append(("temperature", "0.6", "synthetic", {"A": [0.4, 0.5], "B": [0.6, 0.65]}))
    for knob, value, method, accuracies in runs:
        nrmse = {"nrmse/open": 0.2, "nrmse_persistence/open": 0.3, "nrmse/close": 0.4}
        nrmse["nrmse_persistence/close"] = 0.5
        log_run(
            "s1", method=method, classifier="lda", accuracies=accuracies,
            overrides=(f"+ablation={knob}_{value}",),
            metrics=None if method.startswith("self") else nrmse,
        )  # fmt: skip
    out = tmp_path / "r"
    assert report_main(["--tracking-uri", uri, "--out", str(out)]) == 0
    points = json.loads((out / "report.json").read_text())["ablation"]
    assert [(p["knob"], p["value"]) for p in points] == [
        ("reference", "self"), ("reference", "self_balanced"), ("temperature", "0.6"),
        ("temperature", "1.0"),
    ]  # fmt: skip
    assert {p["control"] for p in points} == {"self_balanced"}
    control, hot = points[1], points[3]
    pooled = [a for values in SYNTHETIC.values() for a in values]
    assert control["p_over_self"] is None and control["nrmse"] is None
    assert control["estimate"] is None and control["verdict"] is None
    # Self itself is read against the control: what balancing the intents is worth
    assert points[0]["estimate"] is not None and points[0]["nrmse"] is None
    # the subject the unit: temperature 1.0 gains 0.3 on A and 0.225 on B (shift 0.2625,
    # interval [0.225, 0.3]); 2 subjects give a two-sided p >= 1/2 and 3 points a Holm floor of
    # 1, so no test is run: no p-value at all, the estimates with their intervals
    assert hot["n_subjects"] == 2 and hot["estimate"] == pytest.approx(0.2625)
    assert (hot["ci_low"], hot["ci_high"]) == pytest.approx((0.225, 0.3))
    assert hot["p_floor"] == pytest.approx(1 / 4)
    assert hot["holm_floor"] == pytest.approx(1.0) and hot["tested"] is False
    assert hot["verdict"] == "not testable"
    for point in (points[0], *points[2:]):
        assert point["p_over_self"] is point["p_signed_rank"] is point["p_ranksum"] is None
    assert hot["accuracy"] == pytest.approx(np.mean(pooled))
    assert hot["nrmse"] == pytest.approx(0.3)
    assert (out / "figures" / "ablation.png").stat().st_size > DRAWN_PNG_BYTES
    markdown = (out / "report.md").read_text()
    first, details = markdown.split("## Details")
    assert "## Design choices (ablation)" in details
    assert "| temperature | 1.0 | 85.0 ± 7.9 | +26.2 [+22.5, +30.0] | not testable | 0.300 |" in (
        details
    )
    assert "LDA Δ Self (bal.) [CI]" in details
    # each point's accuracy table is the appendix's: the grid holds their numbers
    assert "| Classifier | Method |" not in markdown
    assert "| Classifier | Method |" in (out / "appendix.md").read_text()
    prose = " ".join(details.split())
    assert "Smallest attainable p at this n (2 subjects): 0.25" in prose
    assert "so no test is run" in prose
    # findings first: the points' verdicts, shifts and figure before the details
    assert "](figures/ablation.png)" in first
    assert "| temperature=1.0 | +26.2 [+22.5, +30.0] | not testable |" in first
    first = " ".join(first.split())
    assert "against Self (bal.) with the same classifier, over 2 subjects: 3 not testable of 3" in (
        first
    )
    assert "LDA from temperature=0.6" in first and "to temperature=1.0 +26.2" in first
    assert "wholly above zero: 1 of 3 (LDA temperature=1.0)" in first
    summary = json.loads((out / "report.json").read_text())["summary"]
    assert [(e["name"], e["verdict"]) for e in summary] == [
        ("reference=self", "not testable"), ("temperature=0.6", "not testable"),
        ("temperature=1.0", "not testable"),
    ]  # fmt: skip
    assert summary[2]["estimate"] == pytest.approx(0.2625) and summary[2]["margin"] == 0.02
    assert {e["baseline"] for e in summary} == {"self_balanced"}


def synthetic_run_with_a_panel(log_run, store, tmp_path) -> str:
    run_id = log_run("s1", method="synthetic", classifier="lda", accuracies=SYNTHETIC)
    figure = tmp_path / "tsne.png"
    figure.write_bytes(b"\x89PNG\r\n\x1a\n")
    MlflowClient(tracking_uri=store).log_artifact(run_id, str(figure), "figures")
    return run_id


def test_a_report_folder_is_lean_portable_and_names_the_panels_runs(
    log_run, store, tmp_path, monkeypatch
):
    run_id = synthetic_run_with_a_panel(log_run, store, tmp_path)
    monkeypatch.chdir(tmp_path)
    assert report_main(["--tracking-uri", store, "--out", "reports/r"]) == 0
    out = tmp_path / "reports" / "r"
    files = sorted(str(p.relative_to(out)) for p in out.rglob("*") if p.is_file())
    assert files == [
        "appendix.md", "figures/accuracy.png", "report.json", "report.md", "tables/condition.tex",
    ]  # fmt: skip
    markdown = (out / "report.md").read_text()
    appendix = (out / "appendix.md").read_text()
    assert run_id in appendix and "figures/tsne.png" in appendix
    assert "tracking URI : sqlite:///m.db" in markdown  # relative to the launch folder
    assert str(tmp_path) not in markdown + appendix + (out / "report.json").read_text()
    rebuild = json.loads((out / "report.json").read_text())["command"]
    assert (
        rebuild == "chatemg-report --tracking-uri sqlite:///m.db --experiment chatemg"
        " --sweep-id s1 --out reports/r"
    )
    assert json.loads((out / "report.json").read_text())["report_run_id"] is None


def test_html_and_run_panels_go_to_a_report_run_in_mlflow(log_run, store, tmp_path):
    synthetic_run_with_a_panel(log_run, store, tmp_path)
    out = tmp_path / "r"
    assert report_main(["--tracking-uri", store, "--out", str(out), "--html", "--run-figures"]) == 0
    assert not list(out.rglob("*.html")) and not (out / "figures" / "runs").exists()
    client = MlflowClient(tracking_uri=store)
    (report_run,) = client.search_runs(
        [client.get_experiment_by_name("chatemg").experiment_id], "tags.report_of = 's1'"
    )
    assert report_run.info.status == "FINISHED"
    assert report_run.info.run_id in (out / "report.md").read_text()
    assert json.loads((out / "report.json").read_text())["report_run_id"] == report_run.info.run_id
    html = Path(
        client.download_artifacts(report_run.info.run_id, "report/report.html", str(tmp_path))
    )
    assert "data:image/png;base64," in html.read_text()
    panels = client.list_artifacts(report_run.info.run_id, "report/figures/runs")
    assert len(panels) == 1
    # the report run is not one of the sweep's runs: a rebuilt report holds the same table
    assert report_main(["--tracking-uri", store, "--out", str(tmp_path / "again")]) == 0
    (table,) = json.loads((tmp_path / "again" / "report.json").read_text())["tables"]
    assert len(table["rows"]) == 1


def test_a_variant_becomes_one_short_title_line_per_override():
    from chatemg.report.plots import variant_lines

    variant = "scenario.query=later_recordings, scenario.support_seconds=1.3"
    assert variant_lines(variant) == "\nquery=later_recordings\nsupport_seconds=1.3"
    assert variant_lines("") == ""


def test_the_quality_table_bolds_what_beats_its_baselines(log_run, store, tmp_path):
    uri = store
    log_run("s1", method="self", classifier="lda", accuracies=SELF)
    quality = {
        "nll/open": 2.0, "nll_floor/open": 2.5, "nll_floor_momentum/open": 2.2,
        "energy/open": 0.30,
        "energy_persistence/open": 0.40, "energy_random_walk/open": 0.35,
        "energy_nearest/open": 0.25, "nrmse/open": 0.05, "nrmse_persistence/open": 0.04,
        "nll/close": 2.6, "nll_floor/close": 2.7, "nll_floor_momentum/close": 2.5,
        "energy/close": 0.5, "energy_persistence/close": 0.45,
        "energy_random_walk/close": 0.6, "discriminative_accuracy/open": 0.7,
        "discriminative_ci_low/open": 0.6, "discriminative_ci_high/open": 0.8,
        "discriminative_floor/open": 0.48, "discriminative_accuracy_persistence/open": 0.99,
        "discriminative_accuracy_random_walk/open": 0.9,
        "discriminative_accuracy/close": 0.95, "discriminative_accuracy_random_walk/close": 0.9,
    }  # fmt: skip
    for classifier, tstr, trtr in (("rf", 0.55, 0.8), ("lda", 0.62, 0.7)):
        log_run(
            "s1", method="synthetic", classifier=classifier, generator="chatemg",
            accuracies=SYNTHETIC, metrics=quality | {"tstr": tstr, "trtr": trtr},
        )  # fmt: skip
    out = tmp_path / "r"
    assert report_main(["--tracking-uri", uri, "--out", str(out)]) == 0
    markdown = (out / "report.md").read_text()
    header = "| Dataset | Scenario | Generator | Intent | NLL |"
    line = next(line for line in markdown.splitlines() if line.startswith(header))
    columns = [cell.strip() for cell in line.strip("|").split("|")]
    rows = _markdown_rows(markdown, header)
    by_intent = {row[3]: dict(zip(columns, row, strict=True)) for row in rows}
    assert set(by_intent) == {"open", "close"}
    assert [by_intent["open"][c] for c in columns[4:11]] == [
        "2.000", "2.500", "2.200", "0.300", "0.400", "0.350", "0.250",
    ]  # fmt: skip
    assert by_intent["close"]["E Nearest"] == "–"
    assert columns[-2:] == ["TSTR / TRTR LDA", "TSTR / TRTR RF"]  # each classifier's run
    assert by_intent["open"]["TSTR / TRTR LDA"] == "62.0 / 70.0"
    assert by_intent["close"]["TSTR / TRTR RF"] == "55.0 / 80.0"
    discriminative = ("Discr.", "D floor", "D Persistence", "D Random walk")
    assert [by_intent["open"][c] for c in discriminative] == [
        "0.700", "0.480", "0.990", "0.900",
    ]  # fmt: skip
    assert "| open | **2.000** | 2.500 | 2.200 | **0.300** | 0.400 |" in markdown
    # below the histogram floor but not the momentum floor; the energy beats neither baseline
    assert "| close | 2.600 | 2.700 | 2.500 | 0.500 | 0.450 |" in markdown
    assert "**0.700**" in markdown and "**0.950**" not in markdown  # below both baselines only
    assert (out / "figures" / "quality.png").stat().st_size > DRAWN_PNG_BYTES
    (numbers,) = json.loads((out / "report.json").read_text())["quality"]
    assert numbers["values"]["energy_nearest"] == {"open": 0.25}
    assert numbers["tstr"] == {"lda": 0.62, "rf": 0.55}
    assert numbers["trtr"] == {"lda": 0.7, "rf": 0.8}
    assert numbers["values"]["discriminative_accuracy"] == {"open": 0.7, "close": 0.95}
    assert numbers["values"]["discriminative_ci_low"] == {"open": 0.6}


def test_the_quality_table_names_each_variants_generator(log_run, store, tmp_path):
    for temperature, nll in ((0.6, 2.0), (1.0, 2.3)):  # two variants of one generator
        log_run(
            "s1", method="synthetic", classifier="lda", accuracies=SYNTHETIC,
            overrides=(f"generator.temperature={temperature}",),
            metrics={"nll/open": nll, "nll_floor/open": 2.5},
        )  # fmt: skip
    out = tmp_path / "r"
    assert report_main(["--tracking-uri", store, "--out", str(out)]) == 0
    rows = _markdown_rows((out / "report.md").read_text(), "| Dataset | Scenario | Generator |")
    assert {(row[2], row[4]) for row in rows} == {
        ("ChatEMG (temperature=0.6)", "2.000"),
        ("ChatEMG (temperature=1.0)", "2.300"),
    }


def test_a_summary_figure_is_stored_with_a_palette_that_keeps_its_colours(tmp_path):
    from matplotlib.figure import Figure
    from PIL import Image

    from chatemg.report.plots import save

    figure = Figure(figsize=(3, 2))
    figure.add_subplot().bar([0, 1], [1, 2], color=["#1f77b4", "#d62728"])
    path = save(figure, tmp_path, "bars")
    image = Image.open(path)
    assert image.mode == "P"
    colours = {rgb for _, rgb in image.convert("RGB").getcolors(maxcolors=256)}
    assert (31, 119, 180) in colours and (214, 39, 40) in colours  # the bars' own colours


def test_each_window_protocol_gets_tables_of_its_own_and_says_which(log_run, store, tmp_path):
    """Issue 36: the paper's released windowing (windows cut from single-intent runs) beside
    chatemg's (every window, labelled by its last step): a variant each, named in the json."""
    for single in ("false", "true"):
        for method in ("self", "synthetic"):
            log_run(
                "s1", method=method, classifier="lda", accuracies=SELF,
                generator="jitter" if method == "synthetic" else "none",
                overrides=(f"window.single_intent={single}",),
            )  # fmt: skip
    out = tmp_path / "r"
    assert report_main(["--tracking-uri", store, "--out", str(out)]) == 0
    tables = json.loads((out / "report.json").read_text())["tables"]
    assert [(t["variant"], t["protocol"]) for t in tables] == [
        ("window.single_intent=false", "all_windows"),
        ("window.single_intent=true", "single_intent_runs"),
    ]


#: Eight subjects: a family of two two-sided tests can reject (2 x 2/256 = 0.016).
SELF8 = {s: [0.6 + 0.02 * i, 0.65 + 0.01 * i] for i, s in enumerate("ABCDEFGH")}


def test_the_headline_can_say_hurts_and_equivalent_and_its_sentences_follow_the_numbers(
    log_run, store, tmp_path
):
    """Issue 35: the tests can say "hurts" and "no different", not only "helps"."""
    hurt = shifted(SELF8, {s: [-0.05 - 0.01 * i, -0.04] for i, s in enumerate(SELF8)})
    wobble = [0.003, -0.003, 0.006, -0.006, 0.002, -0.002, 0.004, -0.005]  # no direction
    same = shifted(SELF8, {s: [w, w] for s, w in zip(SELF8, wobble, strict=True)})
    runs = (
        ("lda", "self_balanced", "none", SELF8), ("lda", "synthetic", "chatemg", hurt),
        ("rf", "self_balanced", "none", SELF8), ("rf", "synthetic", "chatemg", same),
        ("rf", "synthetic", "persistence", shifted(SELF8, {s: [0.03, 0.03] for s in SELF8})),
    )  # fmt: skip
    for classifier, method, generator, accuracies in runs:
        log_run("s1", method=method, classifier=classifier, generator=generator,
            accuracies=accuracies, balanced=accuracies,
        )  # fmt: skip
    out = tmp_path / "r"
    assert report_main(["--tracking-uri", store, "--out", str(out)]) == 0
    numbers = json.loads((out / "report.json").read_text())
    lda, rf = numbers["summary"]
    assert (lda["classifier"], lda["verdict"], rf["verdict"]) == ("lda", "hurts", "equivalent")
    d = subject_differences(hurt, SELF8)
    assert lda["estimate"] == pytest.approx(brute_force_hodges_lehmann(d))
    assert lda["ci_high"] < 0 and lda["margin"] == 0.02
    assert -0.02 < rf["ci_low"] < rf["ci_high"] < 0.02
    assert rf["best_other"] == "Persistence" and lda["balanced_accuracy"]["verdict"] == "hurts"
    balanced = next(t for t in numbers["tables"] if t["metric"] == "balanced_accuracy")
    assert balanced["rows"][0]["recordings"]["A/r1"] == pytest.approx(SELF8["A"][1])
    assert len(numbers["commits"]) == 1 and not numbers["commits"][0].endswith("-dirty")
    markdown = (out / "report.md").read_text()
    first = " ".join(markdown.splitlines()[:40])
    assert "| LDA | 8 |" in first and "**hurts**" in first and "**equivalent**" in first
    assert "1 hurts, 1 equivalent of 2 rows" in " ".join(first.split())
    shift = f"LDA {100 * lda['estimate']:+.1f}; RF {100 * rf['estimate']:+.1f}."
    assert shift in " ".join(first.split())
    assert "Persistence in 1" in " ".join(first.split())
    # a margin of 0.2 points no longer calls RF equivalent: the same numbers, another verdict
    assert report_main(["--tracking-uri", store, "--out", str(out), "--margin", "0.2"]) == 0
    numbers = json.loads((out / "report.json").read_text())
    assert numbers["margin"] == 0.002 and numbers["summary"][1]["verdict"] == "inconclusive"
    assert "--margin 0.2" in numbers["command"]


def test_a_family_too_large_for_its_subjects_says_so_beside_its_inconclusive_rows(
    log_run, store, tmp_path
):
    """9 primary comparisons (ChatEMG vs Self, Self (balanced), Fine-tune x 3 classifiers) over
    8 subjects: the smallest Holm value is 9 x 2 / 2^8 = 0.07, so an interval wholly below zero
    reads not testable (and equivalence is not read either), and the first screen says why."""
    hurt = shifted(SELF8, {s: [-0.05 - 0.01 * i, -0.04] for i, s in enumerate(SELF8)})
    for classifier in ("lda", "lda_svd", "rf"):
        for method, accuracies in (
            ("self", SELF8), ("self_balanced", SELF8), ("finetune", SELF8), ("synthetic", hurt),
        ):  # fmt: skip
            log_run("s1", method=method, classifier=classifier, accuracies=accuracies,
                generator="chatemg" if method == "synthetic" else "none")  # fmt: skip
    out = tmp_path / "r"
    assert report_main(["--tracking-uri", store, "--out", str(out)]) == 0
    summary = json.loads((out / "report.json").read_text())["summary"]
    assert len(summary) == 3 and all(e["ci_high"] < 0 for e in summary)
    assert {e["verdict"] for e in summary} == {"not testable"}
    assert {e["tested"] for e in summary} == {False}
    assert summary[0]["holm_floor"] == pytest.approx(9 * 2 / 2**8)
    first = " ".join(" ".join((out / "report.md").read_text().splitlines()[:40]).split())
    assert "In 3 of 3 rows the primary family is too large for its subjects" in first
    assert "(smallest attainable Holm value 0.07 >= 0.05)" in first


def test_the_oracle_bounds_any_generator_and_tstr_carries_its_real_reference(
    log_run, store, tmp_path
):
    """Issue 36 item 2: Oracle (real) - Self (balanced) is the headroom; where its interval lies
    below the margin the headline says no generator can help; quality rows carry tstr_real."""
    gain = shifted(SELF8, {s: [0.06 + 0.01 * i, 0.05] for i, s in enumerate(SELF8)})
    wobble = [0.003, -0.003, 0.006, -0.006, 0.002, -0.002, 0.004, -0.005]
    flat = shifted(SELF8, {s: [w, w] for s, w in zip(SELF8, wobble, strict=True)})
    quality = {"nll/open": 2.0, "tstr": 0.5, "tstr_real": 0.8, "tstr_real_pure": 0.9}
    runs = (
        ("lda", "self_balanced", SELF8, None), ("lda", "oracle", gain, None),
        ("lda", "synthetic", flat, quality),
        ("rf", "self_balanced", SELF8, None), ("rf", "oracle", flat, None),
        ("rf", "synthetic", flat, quality),
    )  # fmt: skip
    for classifier, method, accuracies, metrics in runs:
        log_run("s1", method=method, classifier=classifier, accuracies=accuracies, metrics=metrics)
    out = tmp_path / "r"
    assert report_main(["--tracking-uri", store, "--out", str(out)]) == 0
    numbers = json.loads((out / "report.json").read_text())
    lda, rf = numbers["summary"]
    assert lda["oracle"]["estimate"] == pytest.approx(
        brute_force_hodges_lehmann(subject_differences(gain, SELF8))
    )
    assert lda["oracle"]["ci_low"] > 0.02 and rf["oracle"]["ci_high"] < 0.02
    assert lda["best_other"] == rf["best_other"] == "–"  # the oracle is no method to pick
    (row,) = numbers["quality"]
    assert row["tstr_real"] == {"lda": 0.8, "rf": 0.8} and row["tstr"]["rf"] == 0.5
    assert row["tstr_real_pure"] == {"lda": 0.9, "rf": 0.9} and row["trtr"] == {}
    first = " ".join(" ".join((out / "report.md").read_text().splitlines()[:40]).split())
    assert "| Oracle (real): Δ [95 % CI] |" in first
    assert "in 1 of 2 rows its upper bound lies below the ±2-point margin" in first
