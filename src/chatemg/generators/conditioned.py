"""One intent-conditioned ChatEMG network for every intent, and the models a fold trains.

The paper trains one model per intent, each on that intent's chunks only.
:class:`ConditionedChatEMGGenerator` trains one network with an intent embedding
(``ChatEMGConfig.n_intents``) on all intents' chunks together, three times the data per
model, the trunk shared and only the embedding telling the intents apart. Each intent's
generator is a view of it (:meth:`ConditionedChatEMGGenerator.view`): a plain
:class:`~chatemg.generators.chatemg.ChatEMGGenerator` whose network is the trained one with the
intent's embedding folded in (``TwoBranchBackbone.for_intent``), so sampling, the likelihood
and everything downstream of the per-intent interface work on it unchanged.

:class:`IntentModel` is what a benchmark fold trains, stores and counts: an intent's own
generator, or (:class:`SharedIntentModel`) a conditioned one serving every intent.
:func:`intent_models` says which from the generator the config makes.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, fields, replace
from typing import ClassVar

import numpy as np

from chatemg.generators.chatemg import ChatEMGGenerator
from chatemg.generators.interface import IntentGenerator
from chatemg.generators.networks.model import ChatEMGConfig, preset
from chatemg.generators.networks.recipe import IntentChunks
from chatemg.intents import INTENTS, Intent


@dataclass
class ConditionedChatEMGGenerator(ChatEMGGenerator):
    """One ChatEMG network for all intents: :meth:`fit` takes :class:`IntentChunks`, and
    :meth:`view` gives each intent's generator (the network itself needs an intent to run).

    The data-dependent start (the step prior) reads the pooled chunks of every intent, as
    training does; the validation split holds out, per intent, the chunks that intent's own
    model would (:func:`~chatemg.generators.networks.recipe.split_by_intent`).
    """

    model: ChatEMGConfig = field(default_factory=lambda: preset("chatemg", n_intents=len(INTENTS)))

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.model.n_intents != len(INTENTS):
            raise ValueError(
                f"a conditioned generator serves the {len(INTENTS)} intents; got"
                f" n_intents={self.model.n_intents}"
            )
        if self.coupling:
            raise ValueError(
                "coupling: the copula is fitted on one intent's chunks; use one model per"
                " intent (generator=chatemg_joint), not the conditioned one"
            )

    def view(self, intent: Intent) -> ChatEMGGenerator:
        """The generator of ``intent``: this one's settings, the network with the intent's
        embedding folded in, and this fit's training result."""
        if self.network is None:
            raise RuntimeError(f"{type(self).__name__}.view() before fit() or load()")
        settings = {f.name: getattr(self, f.name) for f in fields(ChatEMGGenerator)}
        view = ChatEMGGenerator(**{**settings, "model": replace(self.model, n_intents=0)})
        view.network = self.network.for_intent(int(intent)).to(self.device).eval()
        view.result = self.result
        return view


@dataclass(frozen=True)
class IntentModel:
    """One model a fold trains and the intents it serves: here an intent's own generator."""

    generator: IntentGenerator
    intents: tuple[Intent, ...]
    #: Whether one model serves several intents (its store entry then holds them all).
    shared: ClassVar[bool] = False

    @property
    def label(self) -> str:
        """The served intents' labels, ``-``-joined (``open``; ``relax-open-close``)."""
        return "-".join(intent.label for intent in self.intents)

    def training_chunks(self, chunks: Mapping[Intent, Sequence[np.ndarray]]) -> Sequence:
        """What its ``fit`` takes, from the fold's chunks by intent."""
        (intent,) = self.intents
        return chunks[intent]

    def views(self) -> dict[Intent, IntentGenerator]:
        """The generator of each served intent (after fit or load)."""
        (intent,) = self.intents
        return {intent: self.generator}


@dataclass(frozen=True)
class SharedIntentModel(IntentModel):
    """One intent-conditioned generator serving every intent in ``intents``."""

    generator: ConditionedChatEMGGenerator
    shared: ClassVar[bool] = True

    def training_chunks(self, chunks: Mapping[Intent, Sequence[np.ndarray]]) -> Sequence:
        return IntentChunks({intent: chunks[intent] for intent in self.intents})

    def views(self) -> dict[Intent, IntentGenerator]:
        return {intent: self.generator.view(intent) for intent in self.intents}


def intent_models(
    make: Callable[[], IntentGenerator], intents: Sequence[Intent]
) -> list[IntentModel]:
    """The models that give ``intents`` their generators: one conditioned model for all of
    them when ``make`` builds one, else one ``make()`` per intent, in order."""
    first = make()
    if isinstance(first, ConditionedChatEMGGenerator):
        return [SharedIntentModel(first, tuple(intents))]
    generators = [first, *(make() for _ in intents[1:])]
    return [IntentModel(g, (i,)) for g, i in zip(generators, intents, strict=True)]
