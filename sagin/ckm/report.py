"""CKM accuracy report: ``python -m sagin.ckm report``.

Builds maps at several measurement densities and measures, on held-out random locations:

* NMSE [dB] of each feature group (path gains, excess lengths, directions) against the truth;
* the RMSE [dB] of the per-candidate channel gains (the observation features) and how often the
  map picks the same best rigid-body shift as the truth;
* the relative error of the per-UAV secrecy rates and of the swarm SEE computed from the map's
  channels instead of the true ones (same positions, links, shifts and fast fading).

It prints a table and writes it as CSV and markdown; the CLI draws one map beside its error
(:mod:`sagin.plots.ckm`).
"""

from __future__ import annotations

import csv
import dataclasses
import time
from collections.abc import Callable
from pathlib import Path
from typing import NamedTuple

import numpy as np

from sagin.ckm.csi import CKMCSI, PerfectCSI
from sagin.ckm.features import path_features
from sagin.ckm.kriging import measurement_locations
from sagin.ckm.map import ChannelKnowledgeMap, build_map
from sagin.config import CKMConfig
from sagin.phy import channel
from sagin.phy.scenario import Scenario

__all__ = ["AccuracyRow", "evaluate_map", "run_report"]

GROUPS = ("gain_db", "fraction", "excess_m", "aod", "aoa")


class AccuracyRow(NamedTuple):
    """Accuracy of one map on held-out locations."""

    spacing_m: float
    num_measurements: int
    build_s: float
    nmse_db: dict[str, float]
    """Feature group -> NMSE [dB] (both A2G BSs pooled)."""
    gain_rmse_db: float
    """RMSE of the per-candidate (A2G link, shift) channel gains, in dB of gain ratio."""
    best_shift_agreement: float
    """Fraction of (location, BS) where the map's best shift is the true best shift."""
    rate_rel_error: float
    """mean |R_ckm - R_true| / mean R_true over UAVs and trials."""
    see_rel_error: float
    """mean |SEE_ckm - SEE_true| / SEE_true over trials (swarm SEE of one slot)."""


def _nmse_db(est: np.ndarray, true: np.ndarray) -> float:
    """``10 log10(sum |e|^2 / sum |t - mean t|^2)``: error relative to the feature's spread."""
    centred = true - true.mean(axis=0, keepdims=True)
    return float(10 * np.log10(np.sum((est - true) ** 2) / max(np.sum(centred**2), 1e-300)))


def evaluate_map(
    scenario: Scenario,
    ckm: ChannelKnowledgeMap,
    num_points: int = 400,
    num_trials: int = 20,
    seed: int = 12345,
) -> tuple[dict[str, float], float, float, float, float]:
    """Accuracy of ``ckm`` on held-out locations (seeded, independent of the campaign)."""
    rng = np.random.default_rng(seed)
    a = scenario.config.area
    pts = rng.uniform([a.x_min_m, a.y_min_m], [a.x_max_m, a.y_max_m], (num_points, 2))
    names = ckm.feature_names
    perfect, mapped = PerfectCSI(scenario), CKMCSI(scenario, ckm)
    est_all, true_all = [], []
    for bs in range(scenario.num_a2g):
        est_all.append(ckm.query_features(bs, pts))
        true_all.append(path_features(channel.a2g_paths(scenario, bs, pts)))
    est, true = np.concatenate(est_all), np.concatenate(true_all)
    nmse = {}
    for g in GROUPS:
        idx = [i for i, n in enumerate(names) if n.startswith(g)]
        nmse[g] = _nmse_db(est[:, idx], true[:, idx])
    cand = scenario.ma_nominal_m[None] + scenario.ma_shifts_m[:, None, :]
    g_true = perfect.candidate_gains(pts, 0, cand, agents=[])[:, : scenario.num_a2g]
    g_ckm = mapped.candidate_gains(pts, 0, cand, agents=[])[:, : scenario.num_a2g]
    gain_rmse = float(np.sqrt(np.mean((10 * np.log10(g_ckm / g_true)) ** 2)))
    agree = float(np.mean(g_true.argmax(-1) == g_ckm.argmax(-1)))
    # Rates: random positions, links within capacity, shifts; the same fading for both.
    u = scenario.num_uavs
    rate_err, rate_ref, see_err = 0.0, 0.0, []
    slots = np.repeat(np.arange(scenario.num_bs), scenario.capacity)
    for _ in range(num_trials):
        pos = rng.uniform([a.x_min_m, a.y_min_m], [a.x_max_m, a.y_max_m], (u, 2))
        links = rng.permutation(slots)[:u]
        ma = (
            scenario.ma_nominal_m[None]
            + scenario.ma_shifts_m[rng.integers(0, len(cand), u)][:, None]
        )
        fading = channel.draw_fast_fading(rng, scenario)
        r_true = perfect.slot_rates(pos, links, ma, 0, fading).ergodic_rate()
        r_ckm = mapped.slot_rates(pos, links, ma, 0, fading).ergodic_rate()
        rate_err += float(np.abs(r_ckm - r_true).sum())
        rate_ref += float(r_true.sum())
        see_err.append(abs(r_ckm.sum() - r_true.sum()) / max(r_true.sum(), 1e-12))
    return nmse, gain_rmse, agree, rate_err / rate_ref, float(np.mean(see_err))


def run_report(
    scenario: Scenario,
    cfg: CKMConfig,
    spacings_m: list[float],
    out_dir: Path,
    progress: bool = True,
    on_map: Callable[[float, ChannelKnowledgeMap], object] | None = None,
) -> list[AccuracyRow]:
    """Build a map per spacing, evaluate it, write the CSV and markdown tables into
    ``out_dir``; ``on_map(spacing_m, map)`` sees each map (the CLI draws the default one,
    :func:`sagin.plots.ckm.plot_map_error`)."""
    rows = []
    out_dir.mkdir(parents=True, exist_ok=True)
    for sp in spacings_m:
        c = dataclasses.replace(cfg, spacing_m=sp, layout="grid")
        t0 = time.perf_counter()
        ckm = build_map(scenario, c, progress=progress)
        build_s = time.perf_counter() - t0
        nmse, grmse, agree, rerr, serr = evaluate_map(scenario, ckm)
        n_meas = len(measurement_locations(scenario, c))
        rows.append(AccuracyRow(sp, n_meas, build_s, nmse, grmse, agree, rerr, serr))
        if on_map is not None:
            on_map(sp, ckm)
    _write_tables(rows, out_dir)
    return rows


def _table(rows: list[AccuracyRow]) -> tuple[list[str], list[list[str]]]:
    head = [
        "spacing_m",
        "N_CKM",
        "build_s",
        *(f"nmse_{g.removesuffix('_db')}_db" for g in GROUPS),
        "gain_rmse_db",
        "best_shift_agree",
        "rate_rel_err",
        "see_rel_err",
    ]
    body = [
        [
            f"{r.spacing_m:g}",
            str(r.num_measurements),
            f"{r.build_s:.1f}",
            *(f"{r.nmse_db[g]:.1f}" for g in GROUPS),
            f"{r.gain_rmse_db:.2f}",
            f"{r.best_shift_agreement:.3f}",
            f"{r.rate_rel_error:.4f}",
            f"{r.see_rel_error:.4f}",
        ]
        for r in rows
    ]
    return head, body


def _write_tables(rows: list[AccuracyRow], out_dir: Path) -> None:
    head, body = _table(rows)
    with open(out_dir / "ckm_accuracy.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(head)
        w.writerows(body)
    md = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    md += ["| " + " | ".join(r) + " |" for r in body]
    (out_dir / "ckm_accuracy.md").write_text("\n".join(md) + "\n")


def format_rows(rows: list[AccuracyRow]) -> str:
    """The report as an aligned text table."""
    head, body = _table(rows)
    widths = [max(len(h), *(len(r[i]) for r in body)) for i, h in enumerate(head)]
    lines = ["  ".join(h.rjust(w) for h, w in zip(head, widths, strict=True))]
    lines += ["  ".join(c.rjust(w) for c, w in zip(r, widths, strict=True)) for r in body]
    return "\n".join(lines)
