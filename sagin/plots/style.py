"""One plotting style for every figure of the project.

Sizes readable at a paper's single-column width (3.5 in): 8-9 pt text, thin lines, a light
grid; the Okabe-Ito colour-blind-safe palette; SI-prefixed ticks ("100 k" instead of 100000);
and every figure written twice, as a 300-dpi PNG and a vector PDF beside it.

    with style.context():
        fig, ax = plt.subplots(figsize=style.SINGLE_COLUMN)
        ...
        style.si_ticks(ax.yaxis)
        style.save(fig, "out/figure.png")     # out/figure.png and out/figure.pdf
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import matplotlib
from cycler import cycler
from matplotlib.axis import Axis
from matplotlib.figure import Figure
from matplotlib.ticker import EngFormatter

__all__ = [
    "DOUBLE_COLUMN",
    "DPI",
    "PALETTE",
    "RC",
    "SINGLE_COLUMN",
    "color",
    "context",
    "save",
    "si_ticks",
]

PALETTE = (
    "#0072B2",  # blue
    "#E69F00",  # orange
    "#009E73",  # bluish green
    "#D55E00",  # vermillion
    "#CC79A7",  # reddish purple
    "#56B4E9",  # sky blue
    "#F0E442",  # yellow
    "#000000",  # black
)
"""Okabe & Ito (2008), distinguishable under the common colour-vision deficiencies."""
SINGLE_COLUMN = (3.5, 2.6)
"""Figure size [in] of one column of a two-column paper."""
DOUBLE_COLUMN = (7.16, 2.8)
"""Figure size [in] across both columns."""
DPI = 300
"""Resolution of the PNGs [dots per inch]."""

RC: Any = {
    "font.size": 8,
    "axes.titlesize": 9,
    "axes.labelsize": 8,
    "legend.fontsize": 7,
    "xtick.labelsize": 7,
    "ytick.labelsize": 7,
    "axes.prop_cycle": cycler(color=list(PALETTE)),
    "axes.grid": True,
    "grid.alpha": 0.3,
    "grid.linewidth": 0.5,
    "lines.linewidth": 1.2,
    "lines.markersize": 4,
    "legend.frameon": False,
    "savefig.dpi": DPI,
    "savefig.bbox": "tight",
    "pdf.fonttype": 42,  # TrueType in the PDF: editable text, accepted by publishers
}
"""matplotlib settings of the style (``Any``: matplotlib types the keys as a literal union)."""


def color(i: int) -> str:
    """The ``i``-th colour of :data:`PALETTE` (cycling)."""
    return PALETTE[i % len(PALETTE)]


@contextlib.contextmanager
def context() -> Iterator[None]:
    """Draw inside the style (``matplotlib.rc_context``)."""
    with matplotlib.rc_context(RC):
        yield


def si_ticks(axis: Axis, unit: str = "") -> None:
    """SI-prefixed tick labels on ``axis`` (``100 k``, ``1.2 M``)."""
    axis.set_major_formatter(EngFormatter(unit=unit, sep=" "))


def save(fig: Figure, path: str | os.PathLike[str]) -> Path:
    """Write ``fig`` as ``path`` (PNG, :data:`DPI`) and as a PDF of the same name; returns
    the PNG's path."""
    out = Path(path).with_suffix(".png")
    out.parent.mkdir(parents=True, exist_ok=True)
    with matplotlib.rc_context({"pdf.fonttype": 42}):
        fig.savefig(out, format="png", dpi=DPI, bbox_inches="tight")
        # No creation date: the same figure gives the same bytes (committed results).
        fig.savefig(
            out.with_suffix(".pdf"), format="pdf", bbox_inches="tight",
            metadata={"CreationDate": None},
        )  # fmt: skip
    return out
