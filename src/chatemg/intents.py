"""The three intents a hand orthosis acts on, the label codes that stand for them, and how
figures show them.

Every reader maps its dataset's own classes onto these codes, so everything downstream
(windows, classifiers, reports) speaks one vocabulary.
"""

from enum import IntEnum


class Intent(IntEnum):
    """Per-sample intent label; ``NONE`` marks samples that belong to no intent."""

    NONE = -1
    RELAX = 0
    OPEN = 1
    CLOSE = 2

    @property
    def label(self) -> str:
        """Lower-case name used in tables, JSON and config keys (``relax``, ``open``, ...)."""
        return self.name.lower()

    @property
    def colour(self) -> str:
        """Its colour in every figure that tells intents apart (:data:`COLOURS`)."""
        return COLOURS[self]


#: The intents a classifier predicts and a generator is trained for, in label order.
INTENTS: tuple[Intent, ...] = (Intent.RELAX, Intent.OPEN, Intent.CLOSE)

#: How figures show each intent: an intent's display is here, beside its label (relax grey, the
#: hand opening green, closing red), as a method's or a generator's is its config's display
#: block.
COLOURS: dict[Intent, str] = {
    Intent.NONE: "black",
    Intent.RELAX: "tab:gray",
    Intent.OPEN: "tab:green",
    Intent.CLOSE: "tab:red",
}

#: Every code a label array may hold.
LABEL_CODES: frozenset[int] = frozenset(int(i) for i in Intent)
