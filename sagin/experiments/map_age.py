"""A map that ages (``sweep-map-age``): the results.

The world changes after the channel knowledge map was measured (``scenario.world_change``,
MODEL.md "A map that ages"): a share of the scatterers moves, or new buildings block some
direct paths. In each changed world: AO-Joint-CSI there; MAPPO-RBHR-CSI (trained in the old
world, perfect CSI of the new one); MAPPO-RBHR-CKM trained in the old world on its old map
("aged"), on a map measured again ("remapped", the offline refresh) and on its old map
corrected online from the swarm's own measurements ("refreshed", ``ckm.refresh``, its
acquisitions counted). The CKM arm's loss to the change is remapped minus aged; the online
refresh recovers the share (refreshed - aged) / (remapped - aged) of it. Each count of new
blockers is flown in several worlds (where they stand; ``age_points.BLOCKER_WORLDS``) and
pooled over their missions: one layout's shadow depends on where its first blockers fall
more than on how many there are.

Outputs (``<experiment>/results/``, :func:`write_map_age`): ``map_age.csv`` / ``.md``,
``map_age.png`` (against the share moved) and ``map_age_blockers.png`` (against the blockers).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from sagin.experiments.age_points import PERFECT, REFRESH, REMAP, Change, changes, parse_label
from sagin.experiments.records import RunRecord, write_csv
from sagin.experiments.runfiles import FINAL_EVALUATION, read_evaluation
from sagin.experiments.tables import matrix_ratio, ratio_cell, see_cell, seed_mean
from sagin.plots.experiments import map_age_figure

__all__ = ["curve_rows", "map_age_rows", "write_map_age"]

_CKM, _CSI, _AO = "mappo-rbhr-ckm", "mappo-rbhr-csi", "ao-joint-csi"


def _flown(
    records: Sequence[RunRecord], label: str, suffix: str | None
) -> tuple[tuple[int, ...], np.ndarray] | None:
    """``(seeds, (S, K) SEE)`` of the final models of ``label``'s runs in the changed world
    ``suffix`` (None: their own evaluation), in seed order; None where none flew it."""
    seeds, rows = [], []
    for rec in sorted(records, key=lambda r: r.spec.seed):
        if rec.spec.label != label:
            continue
        if suffix is None:
            see = rec.see_final_bpj
        else:
            path = rec.run_dir / f"{FINAL_EVALUATION}-{suffix}" / "evaluation.csv"
            see = read_evaluation(path) if path.is_file() else None
        if see is not None:
            seeds.append(rec.spec.seed)
            rows.append(see)
    return (tuple(seeds), np.array(rows)) if rows else None


def _is_ao_in(rec: RunRecord, change: Change | None) -> bool:
    """Whether ``rec`` is an AO-Joint-CSI run in the world of ``change`` (None: the map's),
    by its parsed label: ``ao-joint-csi:blocked8`` and ``ao-joint-csi:blocked8w0`` are the
    same world."""
    return parse_label(rec.spec.label) == (_AO, change)


def _ao(
    records: Sequence[RunRecord], change: Change | None
) -> tuple[tuple[int, ...], np.ndarray] | None:
    done = [r for r in sorted(records, key=lambda r: r.spec.seed)
            if _is_ao_in(r, change) and r.see_bpj is not None]  # fmt: skip
    if not done:
        return None
    return tuple(r.spec.seed for r in done), np.array([r.see_bpj for r in done])


def _acquisitions(records: Sequence[RunRecord], suffix: str) -> list[float]:
    """CSI acquisitions of each mission of the CKM runs' refreshed final models
    (``refresh.json`` of their evaluation); empty where none ran."""
    import json

    per: list[float] = []
    for rec in records:
        path = rec.run_dir / f"{FINAL_EVALUATION}-{suffix}" / "refresh.json"
        if rec.spec.label == _CKM and path.is_file():
            per += json.loads(path.read_text())["acquisitions_per_mission"]
    return per


def _ao_acquisitions(records: Sequence[RunRecord], change: Change | None) -> list[float]:
    return [r.counters["acquisitions_per_mission"] for r in records
            if _is_ao_in(r, change) and r.counters]  # fmt: skip


def _shadowed_share(records: Sequence[RunRecord], profile: str, change: Change | None) -> float:
    """The share of the area, at the flight altitude, in a new blocker's shadow of an A2G BS,
    averaged over the A2G BSs (:func:`sagin.phy.blockage.shadowed_share`): the configuration
    of a run of the study (its ``config.yaml``, the experiment's ``--set`` included) with the
    change's overrides. 0 where the change adds no blockers."""
    if change is None or change.kind != "blocked":
        return 0.0
    from sagin.config import (
        Config,
        apply_overrides,
        from_dict,
        load_config,
        load_config_file,
        to_dict,
    )
    from sagin.phy.blockage import shadowed_share

    sets = list(change.overrides())
    base = next((r.run_dir / "config.yaml" for r in records
                 if r.spec.label in (_CKM, _CSI, _AO) and (r.run_dir / "config.yaml").is_file()),
                None)  # fmt: skip
    if base is None:  # the runs' own overrides (the experiment's --set), then the change's
        spec = next((r.spec for r in records if r.spec.label in (_CKM, _CSI, _AO)), None)
        cfg = load_config(profile, overrides=[*(spec.overrides if spec else ()), *sets])
    else:
        cfg = from_dict(Config, apply_overrides(to_dict(load_config_file(base)), sets))
    return float(np.mean(shadowed_share(cfg.scenario)))


def _order(change: Change | None) -> tuple[int, float, int]:
    if change is None:
        return (-1, 0.0, 0)
    return (0 if change.kind == "moved" else 1, change.amount, change.world)


_SERIES = ("ao", "csi", "ckm_aged", "ckm_remapped", "ckm_refreshed", "ckm_perfect")


def _world_series(records: Sequence[RunRecord], c: Change | None) -> dict[str, Any]:
    suffix = None if c is None else c.tag
    return {
        "ao": _ao(records, c),
        "csi": _flown(records, _CSI, suffix),
        "ckm_aged": _flown(records, _CKM, suffix),
        "ckm_remapped": _flown(records, _CKM, None if c is None else f"{suffix}-{REMAP}"),
        "ckm_refreshed": _flown(records, _CKM, None if c is None else f"{suffix}-{REFRESH}"),
        "ckm_perfect": _flown(records, _CKM, PERFECT if c is None else f"{suffix}-{PERFECT}"),
        "refresh_acq": [] if c is None else _acquisitions(records, f"{suffix}-{REFRESH}"),
        "ao_acq": _ao_acquisitions(records, c),
    }


def _pool(parts: list[dict[str, Any]]) -> dict[str, Any]:
    """One level's series pooled over its worlds: each arm's (S, K) matrices side by side,
    (S, W K), the missions of every world together, row i one seed in every world; None
    where a world lacks the arm or flew other seeds (a pooled figure over some of the worlds
    or seeds would mislead)."""
    out: dict[str, Any] = {}
    for name in _SERIES:
        got = [p[name] for p in parts]
        ok = all(g is not None for g in got) and len({g[0] for g in got}) == 1
        out[name] = (got[0][0], np.hstack([g[1] for g in got])) if ok else None
    # a count pools with its SEE series: where that is not pooled (a world lacks it or flew
    # other seeds), neither is the count
    for name, series in (("refresh_acq", "ckm_refreshed"), ("ao_acq", "ao")):
        out[name] = [x for p in parts for x in p[name]] if out[series] is not None else []
    return out


def _paired_means(series: dict[str, Any], names: tuple[str, ...]) -> tuple[float, ...]:
    """The seed means of the series ``names`` over the seeds they all flew (a difference of
    them is paired by seed); NaNs where one is missing or they share no seed."""
    got = [series[n] for n in names]
    if any(g is None for g in got):
        return tuple(float("nan") for _ in names)
    common = sorted(set.intersection(*(set(g[0]) for g in got)))
    if not common:
        return tuple(float("nan") for _ in names)
    return tuple(seed_mean(g[1][[g[0].index(s) for s in common]])[0] for g in got)


def _row(change: str, level: tuple[float, int], world: int | str, share: float,
         c: Change | None, series: dict[str, Any]) -> dict[str, Any]:  # fmt: skip
    moved, blockers = level
    row: dict[str, Any] = {
        "change": change,
        "moved_fraction": moved,
        "new_blockers": blockers,
        "world": world,
        "shadowed_share": share,
    }
    mats = {name: None if series[name] is None else series[name][1] for name in _SERIES}
    for name in _SERIES:
        m, h, n = seed_mean(mats[name])
        row[f"{name}_see_bpj"], row[f"{name}_ci95_bpj"], row[f"{name}_seeds"] = m, h, n
    for name, (a, b) in (("aged_over_remapped", ("ckm_aged", "ckm_remapped")),
                         ("refreshed_over_remapped", ("ckm_refreshed", "ckm_remapped")),
                         ("aged_over_perfect", ("ckm_aged", "ckm_perfect")),
                         ("refreshed_over_perfect", ("ckm_refreshed", "ckm_perfect")),
                         ("aged_over_ao", ("ckm_aged", "ao")),
                         ("csi_over_ao", ("csi", "ao"))):  # fmt: skip
        est, lo, hi = matrix_ratio(mats[a], mats[b])
        row[name], row[f"{name}_low"], row[f"{name}_high"] = est, lo, hi
    # The share of the aged map's loss that the online refresh wins back (of the means over
    # the seeds all three flew), and of its loss against a map without error (what knowing
    # the world is worth).
    for name, ref in (("recovered", "ckm_remapped"), ("recovered_of_perfect", "ckm_perfect")):
        aged, refreshed, best = _paired_means(series, ("ckm_aged", "ckm_refreshed", ref))
        lost, won = best - aged, refreshed - aged
        row[name] = won / lost if c is not None and lost > 0 else float("nan")
    acq, ao_acq = series["refresh_acq"], series["ao_acq"]
    row["refresh_acquisitions_per_mission"] = float(np.mean(acq)) if acq else float("nan")
    row["ao_acquisitions_per_mission"] = float(np.mean(ao_acq)) if ao_acq else float("nan")
    return row


def map_age_rows(records: Sequence[RunRecord], profile: str = "swarm20") -> list[dict[str, Any]]:
    """One row for the map's world, then, per level of change (a share moved, a count of
    blockers), one row per world it was drawn in (:func:`changes`, and any other of an AO arm
    run) and, where there are several, a pooled row (``world`` = ``all``, ``change`` the
    level's tag without its seed) over the missions of all of them: each arm's SEE (final
    models for the learned ones), the IQM ratios of the aged CKM arm over the remapped one
    (what the change costs it) and over AO, and the share of the area newly shadowed.
    ``moved_fraction`` and ``new_blockers`` say the change (0 in the other family)."""
    worlds: set[Change | None] = {None, *changes()}
    for rec in records:
        parsed = parse_label(rec.spec.label)
        if parsed is not None:
            worlds.add(parsed[1])
    rows = [_row("none", (0.0, 0), 0, 0.0, None, _world_series(records, None))]
    changed = sorted((c for c in worlds if c is not None), key=_order)
    for level in dict.fromkeys(c.level for c in changed):
        members = [c for c in changed if c.level == level]
        kind, amount = level
        at = (amount, 0) if kind == "moved" else (0.0, int(amount))
        parts, shares = [], []
        for c in members:
            parts.append(_world_series(records, c))
            shares.append(_shadowed_share(records, profile, c))
            rows.append(_row(c.tag, at, c.world, shares[-1], c, parts[-1]))
        if len(members) > 1:
            tag = f"{kind}{amount:g}"
            rows.append(_row(tag, at, "all", float(np.mean(shares)), members[0], _pool(parts)))
    return rows


def curve_rows(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """The rows of the degradation curve: the map's world, and per level of change its
    pooled row where it was drawn in several worlds, else its one world's."""

    def level(r: dict[str, Any]) -> tuple[float, int]:
        return r["moved_fraction"], r["new_blockers"]

    pooled = {level(r) for r in rows if r["world"] == "all"}
    return [r for r in rows if r["world"] == "all" or level(r) not in pooled]


def _change_text(row: dict[str, Any]) -> str:
    if row["change"] == "none":
        return "none (the map's world)"
    if row["new_blockers"]:
        n = row["new_blockers"]
        text = f"{n} new blocker{'s' if n > 1 else ''}"
        return text + ("" if row["world"] == "all" else f", world {row['world']}")
    return f"{row['moved_fraction']:.0%} moved"


def _acq_text(r: dict[str, Any]) -> str:
    acq, ao_acq = r["refresh_acquisitions_per_mission"], r["ao_acquisitions_per_mission"]
    if np.isnan(acq):
        return "n/a"
    return f"{acq:,.0f}" + ("" if np.isnan(ao_acq) else f" ({ao_acq:,.0f}: {acq / ao_acq:.2%})")


def _recovered_text(r: dict[str, Any]) -> str:
    """``49% / 120%``: the share of the aged map's loss the refresh wins back, against the
    map measured again and against the map without error."""
    return " / ".join("n/a" if np.isnan(r[k]) else f"{r[k]:.0%}"
                      for k in ("recovered", "recovered_of_perfect"))  # fmt: skip


def write_map_age(
    records: Sequence[RunRecord], profile: str, out: Path, figures: bool = True
) -> list[Path]:
    """``map_age.csv`` (every row of :func:`map_age_rows`), ``map_age.md`` (the curve's rows,
    then each world of the levels pooled over several) and (with ``figures``)
    ``map_age.png`` / ``map_age_blockers.png``."""
    rows = map_age_rows(records, profile)
    keys = list(rows[0])
    written = [write_csv(out / "map_age.csv", keys, [[r[k] for k in keys] for r in rows])]
    curve = curve_rows(rows)
    md = [
        f"# sweep-map-age: a map that ages, profile {profile}",
        "",
        "The world changed after the map was measured: a share of the A2G scatterers redrawn "
        "(`scenario.world_change.moved_fraction`), or new buildings on some direct paths "
        "(`new_blockers`, each count in several worlds: where they stand, "
        "`world_change.seed`; pooled over the missions of all of them). The learned arms "
        "trained in the map's world; their final models fly the changed one on the same "
        "evaluation missions: MAPPO-RBHR-CKM on its old map (aged), on a map measured again "
        "after the change (remapped, the offline refresh) and on its old map with the online "
        "refresh (refreshed: served UAVs measure their link, `ckm.refresh`), and on a map "
        "without error (`ckm.perfect`: the true channel of the changed world, what knowing it "
        "exactly is worth to the policy). The loss recovered by the refresh is "
        "(refreshed - aged) / (remapped - aged), then / (without error - aged). Shadowed: the "
        "share of the area, at the flight altitude, where an A2G BS's direct path is newly "
        "blocked (mean over the A2G BSs). SEE [bit/J]: mean over seeds of each seed's mean "
        "over missions, Student-t 95 % CI, (seeds). Ratios: IQM of the per-mission SEE, "
        "hierarchical bootstrap 95 % CI (`sagin.stats.iqm_ratio`).",
        "",
        "| change | shadowed | AO-Joint-CSI | MAPPO-RBHR-CSI | MAPPO-RBHR-CKM, aged map | "
        "MAPPO-RBHR-CKM, remapped | MAPPO-RBHR-CKM, refreshed | MAPPO-RBHR-CKM, map without "
        "error | aged / remapped | refreshed / remapped | aged / without error | loss "
        "recovered by the refresh (of the remap's / of the error-free map's) | its "
        "acquisitions per mission (AO's) | aged / AO | MAPPO-RBHR-CSI / AO |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in curve:
        md.append(
            f"| {_change_text(r)} | {r['shadowed_share']:.0%} | {see_cell(r, 'ao')} | "
            f"{see_cell(r, 'csi')} | {see_cell(r, 'ckm_aged')} | "
            f"{see_cell(r, 'ckm_remapped')} | {see_cell(r, 'ckm_refreshed')} | "
            f"{see_cell(r, 'ckm_perfect')} | {ratio_cell(r, 'aged_over_remapped')} | "
            f"{ratio_cell(r, 'refreshed_over_remapped')} | "
            f"{ratio_cell(r, 'aged_over_perfect')} | {_recovered_text(r)} | "
            f"{_acq_text(r)} | {ratio_cell(r, 'aged_over_ao')} | {ratio_cell(r, 'csi_over_ao')} |"
        )
    in_curve = {id(r) for r in curve}
    each = [r for r in rows if id(r) not in in_curve]
    if each:
        md += [
            "",
            "Each world of the pooled levels:",
            "",
            "| change | shadowed | AO-Joint-CSI | MAPPO-RBHR-CKM, aged map | MAPPO-RBHR-CKM, "
            "remapped | MAPPO-RBHR-CKM, refreshed | MAPPO-RBHR-CKM, map without error | "
            "aged / remapped | loss recovered by the refresh (of the remap's / of the "
            "error-free map's) |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        for r in each:
            md.append(
                f"| {_change_text(r)} | {r['shadowed_share']:.0%} | {see_cell(r, 'ao')} | "
                f"{see_cell(r, 'ckm_aged')} | {see_cell(r, 'ckm_remapped')} | "
                f"{see_cell(r, 'ckm_refreshed')} | {see_cell(r, 'ckm_perfect')} | "
                f"{ratio_cell(r, 'aged_over_remapped')} | {_recovered_text(r)} |"
            )
    path = out / "map_age.md"
    path.write_text("\n".join(md) + "\n")
    written.append(path)
    # one figure per family of changes, each with the map's world (the first row) at 0
    for axis, other, name in (
        ("moved_fraction", "new_blockers", "map_age.png"),
        ("new_blockers", "moved_fraction", "map_age_blockers.png"),
    ):
        family = [r for r in curve if not r[other]]
        if figures and any(r[f"{n}_seeds"] for r in family[1:] for n in ("ao", "csi", "ckm_aged")):
            written.append(map_age_figure(family, out / name, axis))
    return written
