"""The paper's names for everything a reader sees: methods, arms and figures.

One table, used by the figures (legends, ticks, titles) so that a plot says
"MAPPO-RBHR-CKM (proposed)" and "Fig. 4", not ``mappo-rbhr-ckm`` and ``Fig. fig4``. Run
folders, CSV files and command lines keep the code names (the keys here).
"""

from __future__ import annotations

import re

__all__ = ["DISPLAY_NAMES", "display_name", "figure_name", "sweep_value"]

DISPLAY_NAMES: dict[str, str] = {
    "mappo-rbhr-ckm": "MAPPO-RBHR-CKM (proposed)",
    "mappo-rbhr-ckm-bc": "MAPPO-RBHR-CKM, warm start (BC)",
    "mappo-rbhr-csi": "MAPPO-RBHR-CSI",
    "ippo-csi": "IPPO-CSI",
    "maddpg-csi": "MADDPG-CSI",
    "maddpg-csi-per-episode": "MADDPG-CSI, one update per episode",
    "maddpg-csi-per-slot": "MADDPG-CSI, one update per slot",
    "mappo-hr-csi": "MAPPO-HR-CSI (per-antenna MA)",
    "mappo-rb-csi": "MAPPO-RB-CSI (individual reward)",
    "mappo-rbhr-csi-notra": "MAPPO-RBHR-CSI-NoTra",
    "mappo-rbhr-csi-noma": "MAPPO-RBHR-CSI-NoMA",
    "mappo-rbhr-csi-nolink": "MAPPO-RBHR-CSI-NoLink",
    "ao-joint-csi": "AO-Joint-CSI",
    "ao-fpa-csi": "AO-FPA-CSI",
    "ao-gn-csi": "AO-GN-CSI",
    "ao-straight-csi": "AO-Straight-CSI",
    "greedy-ckm": "Greedy-CKM",
    "bound-greedy-ckm": "Per-slot bound (perfect CSI)",
    "random-masked": "Random (masked)",
}
"""Code name -> the name a reader sees (the paper's where it has one)."""

_SWEEP = re.compile(r"^(lr|N_ff|N_sh)=(.+)$")
_SWEEP_NAMES = {"lr": "learning rate", "N_ff": "N_ff", "N_sh": "N_sh"}


def display_name(label: str) -> str:
    """The reader's name of a method or arm: :data:`DISPLAY_NAMES`, sweep values as
    ``N_sh = 9``, anything else unchanged."""
    if label in DISPLAY_NAMES:
        return DISPLAY_NAMES[label]
    m = _SWEEP.match(label)
    return f"{_SWEEP_NAMES[m.group(1)]} = {m.group(2)}" if m else label


def sweep_value(label: str) -> tuple[str, str] | None:
    """``lr=1e-3`` -> ``("learning rate", "1e-3")``: a sweep arm's parameter and value; None
    for any other label."""
    m = _SWEEP.match(label)
    return (_SWEEP_NAMES[m.group(1)], m.group(2)) if m else None


def figure_name(paper_ref: str) -> str:
    """``Fig. fig4`` (the LaTeX label) -> ``Fig. 4``; other references unchanged."""
    return re.sub(r"^Fig\. fig(\d+)([a-z]?)$", r"Fig. \1\2", paper_ref)
