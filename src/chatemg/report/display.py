"""How a report shows a sweep's methods, generators and classifiers, read from its runs.

Every method, generator and classifier config has a ``display`` block (``label``, ``order``,
``colour``; a method's ``adds_windows``, ``control`` or ``bound``, a generator's ``primary``),
and the bench tags each run with it (``method_label``, ``generator_order``, ...). A
:class:`Display` holds those tags per name. Runs logged before the tags existed carry none:
their names are looked up in the shipped configs (:func:`chatemg.config.display_of`), and a
name found in neither is shown as itself, after every known one, in a neutral colour. So
nothing in :mod:`chatemg.report` lists a method, generator or classifier by name: a new one
(one class and one yaml) appears in reports as its yaml says.

A row of an accuracy table is one method, shown by the method's own display block where it
has a label (Self, Fine-tune, Oracle (real)) and else by its generator's (the synthetic
method's rows: ChatEMG, Jitter, ...).
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

import pandas as pd

from chatemg.config import display_of, group_options
from chatemg.tracking import NO_GENERATOR

#: What is shown, each the config group and the tag prefix of its display block.
PARTS = ("method", "generator", "classifier")
#: The order of a name that neither its runs nor a config order: after every ordered one.
UNORDERED = 1_000_000
#: The colour of a name that neither its runs nor a config colour.
NEUTRAL_COLOUR = "black"


def display_tags(tags: Mapping[str, str]) -> dict[str, str]:
    """The display tags among a run's tags (``method_label``, ``generator_primary``, ...)."""
    return {k: v for k, v in tags.items() if any(k.startswith(f"{p}_") for p in PARTS)}


@functools.cache
def configured(part: str, name: str) -> Mapping[str, str]:
    """The shipped config's display block of ``part`` ``name`` (empty if it has none)."""
    return MappingProxyType(display_of(part, name))


@functools.cache
def _options(part: str) -> tuple[str, ...]:
    return tuple(group_options(part))


@dataclass(frozen=True)
class Display:
    """The display blocks of a sweep's names, as its runs were tagged: ``(part, name) ->
    {key: text}``. A name its runs carry no block for reads the shipped config's."""

    tagged: Mapping[tuple[str, str], Mapping[str, str]] = field(default_factory=dict)

    @classmethod
    def of(cls, runs: pd.DataFrame) -> Display:
        """From a sweep's runs: columns ``method``, ``generator``, ``classifier`` and their
        display tags (:func:`display_tags`; the first run of a name that has any wins)."""
        found: dict[tuple[str, str], dict[str, str]] = {}
        for part in PARTS:
            if part not in runs:
                continue
            columns = [c for c in runs.columns if c.startswith(f"{part}_")]
            for name, *values in runs[[part, *columns]].itertuples(index=False):
                block = {
                    c.removeprefix(f"{part}_"): v
                    for c, v in zip(columns, values, strict=True)
                    if isinstance(v, str) and v
                }
                if block and name != NO_GENERATOR:
                    found.setdefault((part, str(name)), block)
        return cls(found)

    def block(self, part: str, name: str) -> Mapping[str, str]:
        """The display block of ``name``: its runs' tags, else its shipped config's."""
        tagged = self.tagged.get((part, name))
        return tagged if tagged is not None else configured(part, name)

    def label(self, part: str, name: str) -> str:
        return self.block(part, name).get("label", name)

    def short(self, part: str, name: str) -> str:
        """The label a column header uses (``short``, else the label)."""
        return self.block(part, name).get("short") or self.label(part, name)

    def order(self, part: str, name: str) -> int:
        try:
            return int(self.block(part, name)["order"])
        except (KeyError, ValueError):
            return UNORDERED

    def colour(self, part: str, name: str) -> str:
        return self.block(part, name).get("colour", NEUTRAL_COLOUR)

    def flag(self, part: str, name: str, key: str) -> bool:
        return self.block(part, name).get(key) == "true"

    def classifier(self, name: str) -> str:
        """A classifier's label (``LDA``, ``RF``, ...)."""
        return self.label("classifier", name)

    def classifier_rank(self, name: str) -> tuple[int, str]:
        """A classifier's place in tables: its order, then its name."""
        return (self.order("classifier", name), name)

    def adds_windows(self, method: str) -> bool:
        """Whether the method's rows add windows to the support set (their windows are draws:
        seeds are replicates, and tables compare them with every other row)."""
        return self.flag("method", method, "adds_windows")

    def primary(self, generator: str) -> bool:
        """Whether the generator's comparisons make a table's primary family (a ChatEMG)."""
        return generator != NO_GENERATOR and self.flag("generator", generator, "primary")

    def _shown_by(self, method: str, generator: str) -> tuple[str, str]:
        """Whose display block shows a row: the method's where it has a label, else its
        generator's."""
        if "label" not in self.block("method", method) and generator != NO_GENERATOR:
            return ("generator", generator)
        return ("method", method)

    def row_label(self, method: str, generator: str) -> str:
        """``Self``, ``Self (balanced)``, ``Oracle (real)``, or the generator's (``ChatEMG``)."""
        return self.label(*self._shown_by(method, generator))

    def row_colour(self, method: str, generator: str) -> str:
        """A row's colour in every figure (Self blue, ChatEMG green, ...)."""
        return self.colour(*self._shown_by(method, generator))

    def row_order(self, method: str, generator: str) -> tuple[int, int, str, str]:
        """A row's place within its classifier: the method's order, then its generator's."""
        order = self.order("generator", generator) if generator != NO_GENERATOR else 0
        return (self.order("method", method), order, method, generator)

    def flagged(self, part: str, key: str) -> str | None:
        """The first name whose block sets ``key`` (a method's ``control``): of the sweep's
        names first, then of the shipped configs'; None where none does."""
        names = [n for p, n in self.tagged if p == part] + list(_options(part))
        return next((n for n in dict.fromkeys(names) if self.flag(part, n, key)), None)

    @property
    def control(self) -> str | None:
        """The method every other row is read against (Self (balanced): ``control: true``)."""
        return self.flagged("method", "control")

    @property
    def control_label(self) -> str:
        control = self.control
        return self.label("method", control) if control else "the control"

    @property
    def control_short(self) -> str:
        control = self.control
        return self.short("method", control) if control else "the control"

    @property
    def bound(self) -> str | None:
        """The method whose windows are real ones of the new context (the oracle: ``bound:
        true``): the bound on any generator, never a "best other method"."""
        return self.flagged("method", "bound")

    @property
    def bound_label(self) -> str:
        bound = self.bound
        return self.label("method", bound) if bound else "the bound"
