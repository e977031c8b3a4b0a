"""A map that ages (``sweep-map-age``): the results.

The world changes after the channel knowledge map was measured (``scenario.world_change``,
MODEL.md "A map that ages"): a share of the scatterers moves, or new buildings block some
direct paths. In each changed world: AO-Joint-CSI there; MAPPO-RBHR-CSI (trained in the old
world, perfect CSI of the new one); MAPPO-RBHR-CKM trained in the old world on its old map
("aged"), on a map measured again ("remapped", the offline refresh) and on its old map
corrected online from the swarm's own measurements ("refreshed", ``ckm.refresh``, its
acquisitions counted). The CKM arm's loss to the change is remapped minus aged; the online
refresh recovers the share (refreshed - aged) / (remapped - aged) of it.

Outputs (``<experiment>/results/``, :func:`write_map_age`): ``map_age.csv`` / ``.md``,
``map_age.png`` (against the share moved) and ``map_age_blockers.png`` (against the blockers).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from sagin.experiments.age_points import REFRESH, REMAP, Change, changes, parse_label
from sagin.experiments.records import RunRecord, write_csv
from sagin.experiments.runfiles import FINAL_EVALUATION, read_evaluation
from sagin.experiments.tables import matrix_ratio, ratio_cell, see_cell, seed_mean
from sagin.plots.experiments import map_age_figure

__all__ = ["map_age_rows", "write_map_age"]

_CKM, _CSI, _AO = "mappo-rbhr-ckm", "mappo-rbhr-csi", "ao-joint-csi"


def _flown(records: Sequence[RunRecord], label: str, suffix: str | None) -> np.ndarray | None:
    """(S, K) SEE of the final models of ``label``'s runs in the changed world ``suffix``
    (None: their own evaluation)."""
    rows = []
    for rec in records:
        if rec.spec.label != label:
            continue
        if suffix is None:
            if rec.see_final_bpj is not None:
                rows.append(rec.see_final_bpj)
            continue
        path = rec.run_dir / f"{FINAL_EVALUATION}-{suffix}" / "evaluation.csv"
        if path.is_file():
            rows.append(read_evaluation(path))
    return np.array(rows) if rows else None


def _ao_label(change: Change | None) -> str:
    return _AO if change is None else f"{_AO}:{change.tag}"


def _ao(records: Sequence[RunRecord], change: Change | None) -> np.ndarray | None:
    label = _ao_label(change)
    rows = [r.see_bpj for r in records if r.spec.label == label and r.see_bpj is not None]
    return np.array(rows) if rows else None


def _acquisitions(records: Sequence[RunRecord], suffix: str) -> float:
    """Mean CSI acquisitions per mission of the CKM runs' refreshed final models
    (``refresh.json`` of their evaluation), NaN where none ran."""
    import json

    per = []
    for rec in records:
        path = rec.run_dir / f"{FINAL_EVALUATION}-{suffix}" / "refresh.json"
        if rec.spec.label == _CKM and path.is_file():
            per += json.loads(path.read_text())["acquisitions_per_mission"]
    return float(np.mean(per)) if per else float("nan")


def _ao_acquisitions(records: Sequence[RunRecord], change: Change | None) -> float:
    label = _ao_label(change)
    per = [r.counters["acquisitions_per_mission"] for r in records
           if r.spec.label == label and r.counters]  # fmt: skip
    return float(np.mean(per)) if per else float("nan")


def _order(change: Change | None) -> tuple[int, float]:
    return (-1, 0.0) if change is None else (0 if change.kind == "moved" else 1, change.amount)


def map_age_rows(records: Sequence[RunRecord]) -> list[dict[str, Any]]:
    """One row for the map's world, then one per changed world (:func:`changes`, and any
    other of an AO arm run): each arm's SEE (final models for the learned ones) and the IQM
    ratios of the aged CKM arm over the remapped one (what the change costs it), and over
    AO. ``moved_fraction`` and ``new_blockers`` say the change (0 in the other family)."""
    worlds: set[Change | None] = {None, *changes()}
    for rec in records:
        parsed = parse_label(rec.spec.label)
        if parsed is not None:
            worlds.add(parsed[1])
    rows = []
    for c in sorted(worlds, key=_order):
        suffix = None if c is None else c.tag
        series = {
            "ao": _ao(records, c),
            "csi": _flown(records, _CSI, suffix),
            "ckm_aged": _flown(records, _CKM, suffix),
            "ckm_remapped": _flown(records, _CKM, None if c is None else f"{suffix}-{REMAP}"),
            "ckm_refreshed": _flown(records, _CKM, None if c is None else f"{suffix}-{REFRESH}"),
        }
        row: dict[str, Any] = {
            "change": "none" if c is None else c.tag,
            "moved_fraction": c.amount if c is not None and c.kind == "moved" else 0.0,
            "new_blockers": int(c.amount) if c is not None and c.kind == "blocked" else 0,
        }
        for name, x in series.items():
            m, h, n = seed_mean(x)
            row[f"{name}_see_bpj"], row[f"{name}_ci95_bpj"], row[f"{name}_seeds"] = m, h, n
        for name, (a, b) in (("aged_over_remapped", ("ckm_aged", "ckm_remapped")),
                             ("refreshed_over_remapped", ("ckm_refreshed", "ckm_remapped")),
                             ("aged_over_ao", ("ckm_aged", "ao")),
                             ("csi_over_ao", ("csi", "ao"))):  # fmt: skip
            est, lo, hi = matrix_ratio(series[a], series[b])
            row[name], row[f"{name}_low"], row[f"{name}_high"] = est, lo, hi
        # The share of the aged map's loss that the online refresh wins back (of the means).
        lost = row["ckm_remapped_see_bpj"] - row["ckm_aged_see_bpj"]
        won = row["ckm_refreshed_see_bpj"] - row["ckm_aged_see_bpj"]
        row["recovered"] = won / lost if c is not None and lost > 0 else float("nan")
        row["refresh_acquisitions_per_mission"] = _acquisitions(records, f"{suffix}-{REFRESH}")
        row["ao_acquisitions_per_mission"] = _ao_acquisitions(records, c)
        rows.append(row)
    return rows


def _change_text(row: dict[str, Any]) -> str:
    if row["new_blockers"]:
        n = row["new_blockers"]
        return f"{n} new blocker{'s' if n > 1 else ''}"
    return f"{row['moved_fraction']:.0%} moved"


def write_map_age(
    records: Sequence[RunRecord], profile: str, out: Path, figures: bool = True
) -> list[Path]:
    """``map_age.csv``, ``map_age.md`` and (with ``figures``) ``map_age.png``."""
    rows = map_age_rows(records)
    keys = list(rows[0])
    written = [write_csv(out / "map_age.csv", keys, [[r[k] for k in keys] for r in rows])]
    md = [
        f"# sweep-map-age: a map that ages, profile {profile}",
        "",
        "The world changed after the map was measured: a share of the A2G scatterers redrawn "
        "(`scenario.world_change.moved_fraction`), or new buildings on some direct paths "
        "(`new_blockers`). The learned arms trained in the map's "
        "world; their final models fly the changed one on the same evaluation missions: "
        "MAPPO-RBHR-CKM on its old map (aged), on a map measured again after the change "
        "(remapped, the offline refresh) and on its old map with the online refresh "
        "(refreshed: served UAVs measure their link, `ckm.refresh`). SEE [bit/J]: mean over "
        "seeds of each seed's mean over missions, Student-t 95 % CI, (seeds). Ratios: IQM "
        "of the per-mission SEE, hierarchical bootstrap 95 % CI (`sagin.stats.iqm_ratio`).",
        "",
        "| change | AO-Joint-CSI | MAPPO-RBHR-CSI | MAPPO-RBHR-CKM, aged map | MAPPO-RBHR-CKM, "
        "remapped | MAPPO-RBHR-CKM, refreshed | aged / remapped | refreshed / remapped | "
        "loss recovered by the refresh | its acquisitions per mission (AO's) | aged / AO | "
        "MAPPO-RBHR-CSI / AO |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        rec = "n/a" if np.isnan(r["recovered"]) else f"{r['recovered']:.0%}"
        acq, ao_acq = r["refresh_acquisitions_per_mission"], r["ao_acquisitions_per_mission"]
        acq_text = (
            "n/a"
            if np.isnan(acq)
            else f"{acq:,.0f}"
            + ("" if np.isnan(ao_acq) else f" ({ao_acq:,.0f}: {acq / ao_acq:.2%})")
        )
        md.append(
            f"| {_change_text(r)} | {see_cell(r, 'ao')} | {see_cell(r, 'csi')} | "
            f"{see_cell(r, 'ckm_aged')} | {see_cell(r, 'ckm_remapped')} | "
            f"{see_cell(r, 'ckm_refreshed')} | "
            f"{ratio_cell(r, 'aged_over_remapped')} | "
            f"{ratio_cell(r, 'refreshed_over_remapped')} | {rec} | {acq_text} | "
            f"{ratio_cell(r, 'aged_over_ao')} | {ratio_cell(r, 'csi_over_ao')} |"
        )
    path = out / "map_age.md"
    path.write_text("\n".join(md) + "\n")
    written.append(path)
    # one figure per family of changes, each with the map's world (the first row) at 0
    for axis, other, name in (
        ("moved_fraction", "new_blockers", "map_age.png"),
        ("new_blockers", "moved_fraction", "map_age_blockers.png"),
    ):
        family = [r for r in rows if not r[other]]
        if figures and any(r[f"{n}_seeds"] for r in family[1:] for n in ("ao", "csi", "ckm_aged")):
            written.append(map_age_figure(family, out / name, axis))
    return written
