"""A changing swarm (``sweep-churn``): the results.

At each level ``k`` (``k`` late joiners and ``k`` early leavers per mission,
:mod:`sagin.experiments.churn_points`; MODEL.md "A changing swarm"), on the same evaluation
missions: AO-Joint-CSI at that level; MAPPO-RBHR-CKM trained on the whole swarm and flown at
``k`` without retraining; MAPPO-RBHR-CKM trained at the heavy level and flown at ``k``. Both
learned arms report selected and final models; the ratios are IQM ratios of the final
models' per-mission SEE with the hierarchical bootstrap 95 % CI of
:func:`sagin.stats.iqm_ratio` (and the selected models' over AO).

Outputs (``<experiment>/results/``, :func:`write_churn`): ``churn.csv`` / ``churn.md`` and
``churn.png``.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from sagin.experiments.churn_points import LEVELS, WHOLE, level_of, parse_label, trained_label
from sagin.experiments.records import RunRecord, write_csv
from sagin.experiments.runfiles import EVALUATION, FINAL_EVALUATION, read_evaluation
from sagin.experiments.tables import matrix_ratio, ratio_cell, see_cell, seed_mean
from sagin.plots.experiments import churn_figure

__all__ = ["churn_rows", "write_churn"]

_AO = "ao-joint-csi"


def _flown(records: Sequence[RunRecord], label: str, level: int, final: bool) -> np.ndarray | None:
    """(S, K) SEE of ``label``'s runs' selected or final models at ``level``: their own
    evaluation at their own level, else the transfer folder ``evaluation[-final]-churn<k>``."""
    rows = []
    for rec in records:
        if rec.spec.label != label:
            continue
        if level == level_of(label):
            x = rec.see_final_bpj if final else rec.see_bpj
            if x is not None:
                rows.append(x)
            continue
        folder = f"{FINAL_EVALUATION if final else EVALUATION}-churn{level}"
        path = rec.run_dir / folder / "evaluation.csv"
        if path.is_file():
            rows.append(read_evaluation(path))
    return np.array(rows) if rows else None


def _ao(records: Sequence[RunRecord], level: int) -> np.ndarray | None:
    label = _AO if level == 0 else f"{_AO}:churn{level}"
    rows = [r.see_bpj for r in records if r.spec.label == label and r.see_bpj is not None]
    return np.array(rows) if rows else None


def churn_rows(records: Sequence[RunRecord], profile: str) -> list[dict[str, Any]]:
    """One row per level (:data:`~sagin.experiments.churn_points.LEVELS`' and any other of
    an arm run): each arm's SEE and the IQM ratios of the learned arms over AO and of the
    whole-swarm model over the churn-trained one."""
    levels = {*LEVELS[profile]}
    for rec in records:
        parsed = parse_label(rec.spec.label)
        if parsed is not None:
            levels.add(parsed[1])
    trained = trained_label(profile)
    rows = []
    for k in sorted(levels):
        series = {
            "ao": _ao(records, k),
            "whole_selected": _flown(records, WHOLE, k, final=False),
            "whole_final": _flown(records, WHOLE, k, final=True),
            "trained_selected": _flown(records, trained, k, final=False),
            "trained_final": _flown(records, trained, k, final=True),
        }
        row: dict[str, Any] = {"level": k}
        for name, x in series.items():
            m, h, n = seed_mean(x)
            row[f"{name}_see_bpj"], row[f"{name}_ci95_bpj"], row[f"{name}_seeds"] = m, h, n
        for name, (a, b) in (("whole_over_ao", ("whole_final", "ao")),
                             ("whole_selected_over_ao", ("whole_selected", "ao")),
                             ("trained_over_ao", ("trained_final", "ao")),
                             ("whole_over_trained", ("whole_final", "trained_final"))):  # fmt: skip
            est, lo, hi = matrix_ratio(series[a], series[b])
            row[name], row[f"{name}_low"], row[f"{name}_high"] = est, lo, hi
        rows.append(row)
    return rows


def write_churn(
    records: Sequence[RunRecord], profile: str, out: Path, figures: bool = True
) -> list[Path]:
    """``churn.csv``, ``churn.md`` and (with ``figures``) ``churn.png``."""
    rows = churn_rows(records, profile)
    keys = list(rows[0])
    written = [write_csv(out / "churn.csv", keys, [[r[k] for k in keys] for r in rows])]
    trained = trained_label(profile)
    md = [
        f"# sweep-churn: a changing swarm, profile {profile}",
        "",
        "At level k, k UAVs take off late and k others land early in every mission "
        "(`scenario.mission.late_joiners`, `early_leavers`; who and when drawn from the "
        "mission's seed). MAPPO-RBHR-CKM trained on the whole swarm and MAPPO-RBHR-CKM "
        f"trained at level {level_of(trained)} (`{trained}`) fly every level without "
        "retraining, AO-Joint-CSI each level, on the same evaluation missions (true "
        "channel). SEE [bit/J]: mean over seeds of each seed's mean over missions, Student-t "
        "95 % CI, (seeds). Ratios: IQM of the per-mission SEE (final models unless "
        "'selected'), hierarchical bootstrap 95 % CI (`sagin.stats.iqm_ratio`).",
        "",
        "| k | AO-Joint-CSI | whole-swarm model: selected | whole-swarm model: final | "
        "churn-trained: selected | churn-trained: final | whole / AO | whole (selected) / AO "
        "| churn-trained / AO | whole / churn-trained |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        md.append(
            f"| {r['level']} | {see_cell(r, 'ao')} | {see_cell(r, 'whole_selected')} | "
            f"{see_cell(r, 'whole_final')} | {see_cell(r, 'trained_selected')} | "
            f"{see_cell(r, 'trained_final')} | {ratio_cell(r, 'whole_over_ao')} | "
            f"{ratio_cell(r, 'whole_selected_over_ao')} | {ratio_cell(r, 'trained_over_ao')} | "
            f"{ratio_cell(r, 'whole_over_trained')} |"
        )
    path = out / "churn.md"
    path.write_text("\n".join(md) + "\n")
    written.append(path)
    if figures and any(r[f"{n}_seeds"] for r in rows for n in ("ao", "whole_final")):
        written.append(churn_figure(rows, level_of(trained), out / "churn.png"))
    return written
