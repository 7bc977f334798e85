"""The registered generators as a table, and the ``champion`` alias on the best of each role.

Each registered version (:mod:`chatemg.zoo.registry`) carries its dataset, pool,
intent, generator and training steps as tags; its held-out scores are the metrics its source
run logged for that intent (``nll/<intent>``, ``energy/<intent>``, the baselines' energy
beside them). Lower is better for both scores, so the champion of a role (a registered model:
one dataset and intent) is its version with the lowest score, whatever pool or generator made
it; MLflow keeps an alias on one version of a model, so crowning another moves it.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

from mlflow.exceptions import MlflowException
from mlflow.tracking import MlflowClient

from chatemg.errors import ChatEMGError
from chatemg.tracking import first_line
from chatemg.zoo.registry import KEY_TAG

SCORES = ("nll", "nll_floor", "energy", "energy_persistence", "energy_random_walk")


@dataclass(frozen=True)
class GeneratorVersion:
    """One registered generator version and what a user picks it by."""

    name: str
    version: int
    dataset: str
    pool: str
    generator: str
    intent: str
    steps: str
    run_id: str
    aliases: tuple[str, ...]
    scores: dict[str, float]

    @property
    def uri(self) -> str:
        return f"models:/{self.name}/{self.version}"

    def as_row(self) -> dict[str, Any]:
        return {**asdict(self), "uri": self.uri, "aliases": list(self.aliases)}


def registered_generators(uri: str) -> list[GeneratorVersion]:
    """Every registered generator version on ``uri`` (the ones with a content key)."""
    client = MlflowClient(tracking_uri=uri)
    try:
        versions = client.search_model_versions(f"tags.{KEY_TAG} LIKE '%'")
    except MlflowException as exc:
        raise ChatEMGError(f"model registry of {uri} cannot be read: {first_line(exc)}") from None
    runs: dict[str, dict[str, float]] = {}
    found = []
    for v in versions:
        intent = v.tags.get("intent", "")
        if v.run_id and v.run_id not in runs:
            try:
                runs[v.run_id] = client.get_run(v.run_id).data.metrics
            except MlflowException:  # the run was deleted: the model stays listed
                runs[v.run_id] = {}
        metrics = runs.get(v.run_id or "", {})
        scores = {s: metrics[f"{s}/{intent}"] for s in SCORES if f"{s}/{intent}" in metrics}
        aliases = tuple(getattr(v, "aliases", ()) or ())
        tag = v.tags.get
        found.append(
            GeneratorVersion(
                name=v.name, version=int(v.version), dataset=tag("dataset", ""),
                pool=tag("pool", ""), generator=tag("generator", ""), intent=intent,
                steps=tag("steps", ""), run_id=v.run_id or "", aliases=aliases, scores=scores,
            )
        )  # fmt: skip
    return sorted(found, key=lambda g: (g.dataset, g.intent, g.name, g.version))


def crown(uri: str, score: str = "energy", alias: str = "champion") -> list[GeneratorVersion]:
    """Set ``alias`` on the best version of each registered generator by ``score``; the winners.

    A model none of whose versions has the score keeps the champion it had (none, at first):
    an unscored model is not crowned by default.
    """
    if score not in SCORES:
        raise ChatEMGError(f"unknown score {score!r}; use one of {', '.join(SCORES)}")
    client = MlflowClient(tracking_uri=uri)
    roles: dict[str, list[GeneratorVersion]] = {}
    for g in registered_generators(uri):
        roles.setdefault(g.name, []).append(g)
    winners = []
    for versions in roles.values():
        scored = [g for g in versions if math.isfinite(g.scores.get(score, math.nan))]
        if not scored:
            continue
        best = min(scored, key=lambda g: (g.scores[score], -g.version))
        client.set_registered_model_alias(best.name, alias, str(best.version))
        winners.append(best)
    return winners
