"""What every figure of a report shares: panels, one legend below them, an interval as error
bars, the verdicts' colours, a variant as title lines, and saving as a small PNG.

Each section draws its own figures (:mod:`chatemg.report.accuracy`,
:mod:`chatemg.report.combined`, :mod:`chatemg.report.quality`, ...) on bare
``matplotlib.figure.Figure`` objects: no pyplot, so no global backend state when a sweep
writes its report.
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any

from matplotlib.figure import Figure
from PIL import Image

from chatemg.report.formatting import Shift, variant_text

#: A verdict's colour in every figure that marks one.
VERDICT_COLOURS = {
    "helps": "tab:green", "hurts": "tab:red", "equivalent": "tab:blue",
    "inconclusive": "tab:orange", "not testable": "gray",
}  # fmt: skip


def interval(c: Shift) -> list[list[float]]:
    """A shift's interval as errorbar's ``xerr`` (percentage points either side)."""
    return [[100 * (c.estimate - c.ci_low)], [100 * (c.ci_high - c.estimate)]]


def panels(n: int, per_row: int = 3) -> tuple[Figure, list]:
    """A figure of ``n`` panels, at most ``per_row`` a row (and 0.6 in below for a legend)."""
    columns = min(n, per_row)
    rows = -(-n // columns)
    figure = Figure(figsize=(max(6.0, 4.6 * columns), 4.2 * rows + 0.6))
    axes = figure.subplots(rows, columns, squeeze=False).ravel()
    for ax in axes[n:]:
        ax.set_visible(False)
    return figure, list(axes[:n])


def panel_legend(figure: Figure, axes: Any, fontsize: int) -> None:
    """One legend below all panels, each label once (panels share their series)."""
    handles = {}
    for ax in axes:
        handles.update(zip(*reversed(ax.get_legend_handles_labels()), strict=True))
    figure.legend(
        list(handles.values()), list(handles), loc="lower center", ncol=6, fontsize=fontsize
    )


def save(figure: Figure, folder: Path, stem: str) -> Path:
    """``<stem>.png`` in ``folder`` (a summary figure a repository can afford); its path.

    Stored with a 256-colour palette: a plot has a few flat colours and their anti-aliased
    edges, which the palette keeps to the eye, at ~1/3 of a true-colour PNG's bytes (git keeps
    every regenerated version of every committed report)."""
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=120)
    return save_palette_png(Image.open(buffer), folder, stem)


def save_palette_png(image: Image.Image, folder: Path, stem: str) -> Path:
    """``image`` as ``<stem>.png`` in ``folder`` with a 256-colour palette (see :func:`save`)."""
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{stem}.png"
    palette = image.convert("RGB").quantize(256, method=Image.Quantize.FASTOCTREE)
    palette.save(path, format="PNG", optimize=True)
    return path


def variant_lines(variant: str) -> str:
    """A variant ("scenario.query=..., scenario.support_seconds=...") as short title lines.

    Panels sit side by side: one override per line, without the group prefix, keeps their
    titles from running into each other.
    """
    return "".join(f"\n{part}" for part in variant_text(variant).split(", ") if part)
