"""The most a prompt-completing generator's windows can teach a classifier: TSTR's ceiling.

A synthetic window keeps a real prompt of one intent and continues it in that intent, so it
always holds a single intent. The query windows it is tested on slide over whole motions and
carry the intent of their last step: many span a change of intent. Whatever the generator,
TSTR therefore trains on a different kind of window than TRTR (which draws from every support
window) and than the query. This benchmark measures how much that costs, with real windows
only: the cell's classifier trained on

- ``support``: every support window (the Self baseline, what TRTR draws from);
- ``single_intent``: the real support windows that hold one intent, whole and real: what a
  perfect generator's windows would be at best (prompts come from the same motion);
- ``persistence``: the same windows with every step after the prompt holding the prompt's
  last value (the trivial generator),

and, with ``--store`` and ``--keys`` (a benchmark run's ``generators`` tag: the reuse keys of
each fold's generators), ``synthetic``: the cell's synthetic windows (``n_synthetic`` per
intent, read back from the store the run made them in, so these are the run's windows),
each scored on every query window (``accuracy``) and on the query windows holding one intent
(``accuracy_pure``), per recording, then averaged over a subject's recordings and over
subjects. One JSON line per scenario and classifier:

    CHATEMG_DATA_DIR=... python benchmarks/tstr_ceiling.py --scenario session --classifier lda \
        [--store STORE --keys '{"all": {"relax": KEY, "open": KEY, "close": KEY}}']

``--sweep SWEEP_ID`` (with ``--tracking-uri``) finds the keys and the store instead: that
sweep's synthetic ChatEMG run of the scenario (:func:`chatemg.bench.stored.sweep_generators`).
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable

import pandas as pd
from hydra.utils import instantiate

from chatemg.bench.cell import scored_recordings
from chatemg.bench.job import cell_spec, classifier_config
from chatemg.bench.methods import SelfMethod
from chatemg.bench.sources import job_data
from chatemg.bench.spec import CellSpec, ScoredRecording
from chatemg.bench.stored import StoredSynthesis, add_store_arguments, stored_from
from chatemg.config import compose_job
from chatemg.generators.scoring.scores import persistence_forecast
from chatemg.protocol.scenarios import make_folds
from chatemg.protocol.windows import Windows
from chatemg.provenance import git_sha, machine
from chatemg.synthesis import single_intent_support

TRAINING_SETS = ("support", "single_intent", "persistence")


def training_sets(
    item: ScoredRecording, spec: CellSpec, stored: StoredSynthesis | None
) -> dict[str, Windows]:
    """The windows each row of the ceiling trains on (module doc)."""
    pure = single_intent_support(item.recording, spec.window.length, spec.support_seconds)
    held = persistence_forecast(pure.x, spec.prompt_length).astype(pure.x.dtype)
    sets = {
        "support": item.split.support,
        "single_intent": pure,
        "persistence": Windows(x=held, y=pure.y, ends=pure.ends),
    }
    if stored is not None:
        sets["synthetic"] = stored.windows(item, spec)
    return sets


def recording_scores(
    item: ScoredRecording, spec: CellSpec, make: Callable, stored: StoredSynthesis | None
) -> dict[str, float]:
    """Accuracy on all query windows and on the single-intent ones, per training set."""
    scores: dict[str, float] = {"subject": item.recording.subject}
    for name, windows in training_sets(item, spec, stored).items():
        correct = make().fit(windows.x, windows.y).predict(item.query.x) == item.query.y
        scores[f"{name}/accuracy"] = float(correct.mean())
        scores[f"{name}/accuracy_pure"] = float(correct[item.pure].mean())
        scores[f"{name}/n_train"] = len(windows)
    return scores


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--experiment", default="public")
    parser.add_argument("--scenario", default="session")
    parser.add_argument("--classifier", default="lda")
    add_store_arguments(parser)
    args = parser.parse_args(argv)
    overrides = [f"experiment={args.experiment}", f"scenario={args.scenario}"]
    cfg = compose_job([*overrides, f"classifier={args.classifier}", "+cell=self"])
    spec = cell_spec(cfg, SelfMethod)  # the job's own: same windows, prompts, seeds
    stored = stored_from(parser, args, spec, args.scenario)
    data = job_data(cfg)
    folds = make_folds(data.recordings, data.scenario)
    rows = pd.DataFrame(
        recording_scores(item, spec, lambda: instantiate(classifier_config(cfg)), stored)
        for item in scored_recordings(data.recordings, folds, spec)
    )
    by_subject = rows.groupby("subject").mean(numeric_only=True)
    print(
        json.dumps(
            {
                "experiment": args.experiment,
                "scenario": args.scenario,
                "dataset": data.dataset,
                "classifier": args.classifier,
                "n_subjects": len(by_subject),
                "n_recordings": len(rows),
                "git_sha": git_sha(),
                "machine": machine(),
                **{k: round(float(v), 4) for k, v in by_subject.mean().items()},
            }
        )
    )


if __name__ == "__main__":
    main()
