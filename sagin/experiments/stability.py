"""Training stability of learned runs: drops of the training SEE and the final model's gap.

A run *collapses* when its training SEE, as a moving mean over :data:`WINDOW` missions, stays
more than :data:`DROP` below its running peak for more than :data:`MIN_MISSIONS` consecutive
missions (a drop that lasts, not the noise of one fading draw). The final-vs-best gap compares
the two models a learned run reports on the same evaluation missions: the selected
``best_model.zip`` and ``final_model.zip``.

The training SEE is the sampled policy's, and for CKM arms the map's estimate of it. The
deterministic policy's SEE on the true channel is the validation curve (``training.csv``'s
``eval_see_bpj``, every E/10 missions): a *validation dip* is an evaluation more than
:data:`DROP` below the best one before it (:func:`validation_drops`). The evaluations are
E/10 = 300 missions apart at 3000 missions, more than :data:`MIN_MISSIONS`, so one such
evaluation is a drop that the curve cannot show to be shorter.

    stability.csv / stability.md   one row per learned run, then one per arm
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from sagin.experiments.methods import trains
from sagin.experiments.records import RunRecord, write_csv
from sagin.names import display_name
from sagin.stats import moving_average

__all__ = ["DROP", "MIN_MISSIONS", "WINDOW", "Drops", "ValidationDrops", "stability_rows",
           "training_drops", "validation_drops", "write_stability"]  # fmt: skip

WINDOW = 150
"""Missions of the moving mean the drops are measured on."""
DROP = 0.05
"""Relative fall below the running peak that counts as a drop."""
MIN_MISSIONS = 200
"""A drop lasting longer than this many missions is a collapse."""


class Drops(NamedTuple):
    """Drops of one training curve below its running peak."""

    max_drawdown: float
    """Largest relative fall of the moving mean below its running peak."""
    longest_missions: int
    """Longest stretch of consecutive missions more than :data:`DROP` below the peak."""
    final_over_peak: float
    """The moving mean at the last mission over its peak."""

    @property
    def collapsed(self) -> bool:
        """A drop of more than :data:`DROP` that lasted more than :data:`MIN_MISSIONS`."""
        return self.longest_missions > MIN_MISSIONS


def training_drops(
    see_bpj: NDArray[np.float64], window: int = WINDOW, missions_per_point: int = 1
) -> Drops:
    """Drops of a training SEE curve (one value per logged point, in order).

    :param see_bpj: (P,) training SEE of each logged point [bit/J]; ``P * missions_per_point
        >= window``.
    :param window: the moving mean's width in missions.
    :param missions_per_point: missions between two points: 1 where every mission is logged;
        ``train.episodes_per_update`` where one mission per update is (SB3 logs once per
        rollout, so a rollout of k missions leaves one value), and the lengths are counted in
        missions all the same.
    :raises ValueError: fewer missions than the window, or a stride below 1.
    """
    see = np.asarray(see_bpj, np.float64)
    if missions_per_point < 1:
        raise ValueError(f"missions_per_point must be >= 1, got {missions_per_point}")
    if see.size * missions_per_point < window:
        raise ValueError(
            f"a training curve of {see.size * missions_per_point} missions is shorter than {window}"
        )
    points = max(1, round(window / missions_per_point))
    mean = moving_average(see, points)[points - 1 :]  # full windows only
    peak = np.maximum.accumulate(mean)
    drawdown = 1.0 - mean / peak
    below = np.concatenate([[False], drawdown > DROP, [False]])
    edges = np.flatnonzero(np.diff(below.astype(np.int8)))
    longest = int(np.max(edges[1::2] - edges[::2])) * missions_per_point if edges.size else 0
    return Drops(float(drawdown.max()), longest, float(mean[-1] / peak[-1]))


class ValidationDrops(NamedTuple):
    """Falls of one validation curve (the deterministic policy on the validation missions)
    below its running peak."""

    max_drop: float
    """Largest relative fall of an evaluation below the best evaluation before it."""
    dips: int
    """Evaluations more than :data:`DROP` below the best one before them."""
    first_dip_mission: int | None
    """The mission of the first such evaluation (None: no dip)."""

    @property
    def dipped(self) -> bool:
        """At least one evaluation more than :data:`DROP` below the running peak."""
        return self.dips > 0


def validation_drops(missions: NDArray[np.int64], see_bpj: NDArray[np.float64]) -> ValidationDrops:
    """Falls of a validation curve below its running peak.

    :param missions: (K,) the training mission of each evaluation, increasing.
    :param see_bpj: (K,) the validation SEE of each evaluation [bit/J], K >= 1.
    :raises ValueError: no evaluation, or the two arrays differ in length.
    """
    see = np.asarray(see_bpj, np.float64)
    at = np.asarray(missions, np.int64)
    if see.size == 0 or see.shape != at.shape:
        raise ValueError(
            f"a validation curve needs one mission per evaluation, got {at.shape} and {see.shape}"
        )
    peak = np.maximum.accumulate(see)
    drop = 1.0 - see / peak
    below = np.flatnonzero(drop > DROP)
    first = int(at[below[0]]) if below.size else None
    return ValidationDrops(float(drop.max()), int(below.size), first)


def stability_rows(records: Sequence[RunRecord]) -> list[dict[str, Any]]:
    """One row per learned run with a training curve: its :class:`Drops` and, where both
    models were evaluated, the final model's gap below the selected one [%]."""
    rows = []
    for r in records:
        if not trains(r.spec.kind) or r.training is None:
            continue
        see = r.training.get("train_see_bpj")
        episodes = r.training.get("episode")
        if see is None or episodes is None:
            continue
        logged = np.isfinite(see)
        see, episodes = see[logged], episodes[logged]
        stride = int(np.median(np.diff(episodes))) if episodes.size > 1 else 1
        if see.size * max(stride, 1) < WINDOW:
            continue
        d = training_drops(see, WINDOW, max(stride, 1))
        v = _validation(r.training)
        gap = math.nan
        if r.see_bpj is not None and r.see_final_bpj is not None:
            gap = 100.0 * (1.0 - float(r.see_final_bpj.mean()) / float(r.see_bpj.mean()))
        rows.append(
            {
                "label": r.spec.label,
                "seed": r.spec.seed,
                "missions": int(episodes[-1]),
                "max_drawdown_pct": 100.0 * d.max_drawdown,
                "longest_drop_missions": d.longest_missions,
                "collapsed": d.collapsed,
                "final_over_peak": d.final_over_peak,
                "final_vs_selected_gap_pct": gap,
                "val_max_drop_pct": math.nan if v is None else 100.0 * v.max_drop,
                "val_dips": -1 if v is None else v.dips,
                "val_first_dip_mission": -1
                if v is None or v.first_dip_mission is None
                else v.first_dip_mission,
            }
        )
    return rows


def _validation(training: dict[str, NDArray[Any]]) -> ValidationDrops | None:
    """The validation curve of a run's ``training.csv`` columns (None: it has none)."""
    see = training.get("eval_see_bpj")
    episodes = training.get("episode")
    if see is None or episodes is None:
        return None
    done = np.isfinite(see)
    if not done.any():
        return None
    return validation_drops(episodes[done].astype(np.int64), see[done])


def write_stability(rows: list[dict[str, Any]], out: Path) -> list[Path]:
    """``stability.csv`` (one row per run) and ``stability.md`` (per run, then per arm: the
    fraction of runs that collapsed and the mean final-vs-selected gap)."""
    if not rows:
        return []
    keys = list(rows[0])
    csv_path = write_csv(out / "stability.csv", keys, [[r[k] for k in keys] for r in rows])
    lines = [
        "# Training stability of the learned runs",
        "",
        f"Training SEE as a {WINDOW}-mission moving mean; a *collapse* is a stretch of more "
        f"than {MIN_MISSIONS} missions more than {100 * DROP:.0f} % below the running peak. "
        "Gap: the final model's SEE below the selected model's on the same evaluation missions "
        "(n/a where only the selected model was evaluated). The training SEE is the sampled "
        "policy's, and for CKM arms the map's estimate of it: a true-channel drop of a CKM arm "
        "shows in its validation curve (`training.csv`'s `eval_see_bpj`: the deterministic "
        f"policy on the validation missions). A *validation dip* is an evaluation more than "
        f"{100 * DROP:.0f} % below the best evaluation before it; evaluations are E/10 "
        "missions apart.",
        "",
        "| arm | runs | collapsed | max drop [%] (worst run) | validation dips (runs) | "
        "max validation drop [%] (worst run) | final gap [%] (mean) | final gap [%] (worst) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for label in dict.fromkeys(r["label"] for r in rows):
        mine = [r for r in rows if r["label"] == label]
        gaps = [r["final_vs_selected_gap_pct"] for r in mine]
        no_gap = any(math.isnan(g) for g in gaps)
        gap = "n/a" if no_gap else f"{np.mean(gaps):.2f}"
        worst_gap = "n/a" if no_gap else f"{max(gaps):.2f}"
        vals = [r for r in mine if r["val_dips"] >= 0]
        dips = f"{sum(r['val_dips'] > 0 for r in vals)} of {len(vals)}" if vals else "n/a"
        vdrop = f"{max(r['val_max_drop_pct'] for r in vals):.1f}" if vals else "n/a"
        lines.append(
            f"| {display_name(label)} | {len(mine)} | {sum(r['collapsed'] for r in mine)} | "
            f"{max(r['max_drawdown_pct'] for r in mine):.1f} | {dips} | {vdrop} | {gap} | "
            f"{worst_gap} |"
        )
    lines += [
        "",
        "| arm | seed | missions | max drop [%] | longest drop [missions] | collapsed | "
        "final / peak | validation drop [%] (first dip at mission) | final gap [%] |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        gap = r["final_vs_selected_gap_pct"]
        lines.append(
            f"| {display_name(r['label'])} | {r['seed']} | {r['missions']} | "
            f"{r['max_drawdown_pct']:.1f} | {r['longest_drop_missions']} | "
            f"{'yes' if r['collapsed'] else 'no'} | {r['final_over_peak']:.3f} | "
            f"{_val_cell(r)} | {'n/a' if math.isnan(gap) else f'{gap:.2f}'} |"
        )
    md = out / "stability.md"
    md.write_text("\n".join(lines) + "\n")
    return [csv_path, md]


def _val_cell(row: dict[str, Any]) -> str:
    if row["val_dips"] < 0:
        return "n/a"
    at = row["val_first_dip_mission"]
    return f"{row['val_max_drop_pct']:.1f}" + ("" if at < 0 else f" ({at})")
