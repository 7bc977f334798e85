"""``chatemg-models``: the registered generators, and the champion of each dataset and intent.

Generators are registered one model per role, ``chatemg-generator-<dataset>-<intent>``, a
version per trained generator (:mod:`chatemg.zoo.registry`). ``chatemg-models list`` prints
every version with its pool, training steps, held-out scores (from the run that trained it) and
aliases; ``chatemg-models champion`` sets the ``champion`` alias (``--alias``) on each model's
version with the best held-out score (``--score``, default the energy score; lower is better),
so ``chatemg-adapt --generators relax=models:/chatemg-generator-DATASET-relax@champion,...``
names the best known generators.
"""

from __future__ import annotations

import argparse
import json
import sys

from chatemg.cli.common import add_tracking_argument, command_parser, run_command
from chatemg.tracking import check_reachable
from chatemg.zoo import SCORES, GeneratorVersion, crown, registered_generators


def parser() -> argparse.ArgumentParser:
    p = command_parser("chatemg-models", __doc__)
    add_tracking_argument(p)
    commands = p.add_subparsers(dest="command", required=True)
    listing = commands.add_parser("list", help="the registered generators and their scores")
    listing.add_argument("--dataset", help="only this dataset's generators")
    listing.add_argument("--json", action="store_true", help="one JSON object per line")
    champion = commands.add_parser("champion", help="alias the best version of each model")
    champion.add_argument("--score", default="energy", choices=SCORES)
    champion.add_argument("--alias", default="champion")
    return p


def _line(g: GeneratorVersion) -> str:
    scores = " ".join(f"{k}={v:.3f}" for k, v in g.scores.items()) or "unscored"
    aliases = f" @{','.join(g.aliases)}" if g.aliases else ""
    return f"{g.uri}{aliases}  pool={g.pool} steps={g.steps}  {scores}"


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)

    def body() -> None:
        check_reachable(args.tracking_uri)
        if args.command == "champion":
            for g in crown(args.tracking_uri, args.score, args.alias):
                print(f"{g.dataset} {g.intent}: models:/{g.name}@{args.alias} = {_line(g)}")
            return
        found = [
            g for g in registered_generators(args.tracking_uri)
            if args.dataset in (None, g.dataset)
        ]  # fmt: skip
        for g in found:
            print(json.dumps(g.as_row()) if args.json else _line(g))
        if not found and not args.json:
            print(f"no registered generator on {args.tracking_uri}")

    return run_command("chatemg-models", body)


if __name__ == "__main__":
    sys.exit(main())
