"""The channel-richness study (``sweep-channel``): where does the MA matter?

Axes: the number of paths ``L`` (``scenario.channel.num_paths``), the Rician factor ``K``
(``scenario.channel.rician_k_db``) and the MA region half-width ``D``
(``scenario.ma.region_half_width_wavelengths``, with the largest rigid-body shift
``scenario.ma.max_shift_wavelengths = D`` minus half the nominal aperture, so the outer shifts
touch the region edge as at the default). Each point measures:

1. the static MA gain (training-free, :func:`static_gain_rows`): over a grid of UAV positions
   at the flight altitude and each A2G BS, the best rigid-body shift's beamforming gain over
   the zero shift's (:mod:`sagin.phy.ma_gain`), as a distribution (quartiles, 90th
   percentile) of three numbers: the static channel's (the map's view, independent of ``K``),
   the ergodic gain of the shift the static channel picks (what a map-driven policy gets,
   ``E_f sigma_max^2`` over the fast fading), and the ergodic gain of the best shift for the
   fading statistics (an oracle of the per-slot MA decision);
2. AO-Joint-CSI over AO-FPA-CSI, paired on the evaluation missions (arms of the experiment,
   :mod:`sagin.experiments.channel_points`);
3. MAPPO-RBHR-CSI over MAPPO-RBHR-CSI-NoMA, paired likewise (learned arms: expensive;
   ``--only 'ao-*'`` runs the AO arms alone).

Outputs (``<experiment>/results/``, :func:`write_channel`): ``static_gain.csv`` / ``.md``,
``channel.csv`` / ``.md`` (the paired gains per point) and ``channel.png`` / ``.pdf``.
``python -m sagin.experiments.channel --profile swarm20 --out DIR`` writes the static gain
alone (no runs).
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from sagin.config import load_config
from sagin.experiments.channel_points import (
    PAIRS,
    ChannelPoint,
    channel_points,
    half_aperture_wavelengths,
    parse_label,
)
from sagin.experiments.records import RunRecord, write_csv
from sagin.experiments.registry import RunSpec
from sagin.experiments.tables import per_mission_see
from sagin.names import display_name
from sagin.phy import channel, ma_gain
from sagin.phy.scenario import Scenario, build_scenario
from sagin.plots.experiments import channel_figure
from sagin.stats import mean_ci95

__all__ = [
    "GRID_STEP_M",
    "REALIZATIONS",
    "channel_rows",
    "point_overrides",
    "position_grid_m",
    "shift_gains_db",
    "static_gain_rows",
    "write_channel",
    "write_static_gain",
]

GRID_STEP_M = 10.0
"""Spacing of the grid of UAV positions of the static gain [m]: 51 x 51 over the area."""
REALIZATIONS = 32
"""Fast-fading realizations of the ergodic gains (drawn once per point and BS, shared by the
shifts, as in a slot of the simulator)."""
GAIN_SEED = 0
"""Seed of those realizations."""
QUANTILES = (0.25, 0.5, 0.75, 0.9)


def point_overrides(specs: Sequence[RunSpec]) -> dict[ChannelPoint, tuple[str, ...]]:
    """Each point of ``specs`` (by label) -> the overrides of its first run (the profile's,
    ``--set``'s and the point's), in the order of the specs."""
    out: dict[ChannelPoint, tuple[str, ...]] = {}
    for s in specs:
        parsed = parse_label(s.label)
        if parsed is not None:
            out.setdefault(parsed[1], s.overrides)
    return out


# ----------------------------------------------------------------------- static gain


def position_grid_m(scenario: Scenario, step_m: float = GRID_STEP_M) -> np.ndarray:
    """(P, 2) UAV positions on a square grid over the area, ``step_m`` apart [m]."""
    a = scenario.config.area
    xs = np.arange(a.x_min_m, a.x_max_m + 1e-9, step_m)
    ys = np.arange(a.y_min_m, a.y_max_m + 1e-9, step_m)
    xx, yy = np.meshgrid(xs, ys, indexing="ij")
    return np.stack([xx.ravel(), yy.ravel()], -1)


def shift_gains_db(
    scenario: Scenario,
    bs: int,
    positions_m: np.ndarray,
    realizations: int = REALIZATIONS,
    seed: int = GAIN_SEED,
    chunk: int = 256,
) -> dict[str, np.ndarray]:
    """The three best-shift gains [dB] of A2G BS ``bs`` at ``positions_m`` (P, 2).

    ``static``: the static channel's (the map's view); ``ergodic_map``: ``E_f sigma_max^2`` of
    the shift the static channel picks; ``ergodic_best``: of the best shift for the fading
    statistics (each against the zero shift's). The true paths of the channel model
    (:func:`sagin.phy.channel.a2g_paths`); positions in chunks of ``chunk`` to bound memory.
    """
    cand = ma_gain.shift_candidates_m(scenario.ma_nominal_m, scenario.ma_shifts_m)
    zero = int(np.argmin(np.linalg.norm(scenario.ma_shifts_m, axis=1)))
    if np.linalg.norm(scenario.ma_shifts_m[zero]) > 1e-12:
        raise ValueError("scenario.ma.num_shifts: the shift grid has no zero shift (odd "
                         "sqrt(N_sh) needed)")  # fmt: skip
    wl = float(scenario.wavelength_m[bs])
    tx = scenario.a2g_elements_m[bs]
    rng = np.random.default_rng([seed, bs])
    model = channel.channel_model(scenario)
    out: dict[str, list[np.ndarray]] = {"static": [], "ergodic_map": [], "ergodic_best": []}
    for lo in range(0, len(positions_m), chunk):
        paths = channel.a2g_paths(scenario, bs, positions_m[lo : lo + chunk])
        fading = model.fast_fading(rng, (realizations, *paths.power.shape), scenario)
        static = ma_gain.static_shift_gains(paths, cand, tx, wl)
        ergodic = ma_gain.ergodic_shift_gains(paths, cand, tx, wl, fading)
        out["static"].append(ma_gain.best_shift_gain_db(static, zero))
        out["ergodic_map"].append(ma_gain.best_shift_gain_db(ergodic, zero, static))
        out["ergodic_best"].append(ma_gain.best_shift_gain_db(ergodic, zero))
    return {k: np.concatenate(v) for k, v in out.items()}


def static_gain_rows(
    profile: str,
    points: Mapping[ChannelPoint, Sequence[str]],
    step_m: float | None = None,
    realizations: int | None = None,
) -> list[dict[str, Any]]:
    """One row per point, A2G BS (and ``all``, both pooled) and gain kind (:func:`shift_gains_db`):
    the quartiles, the 90th percentile and the mean of the best-shift gain over the grid of
    positions [dB], and the share of positions above 1 dB.

    :param points: each point -> the overrides of its configuration (``profile`` then these).
    :param step_m: position grid spacing [m] (default :data:`GRID_STEP_M`).
    :param realizations: fast-fading realizations (default :data:`REALIZATIONS`).
    """
    step_m = GRID_STEP_M if step_m is None else step_m
    realizations = REALIZATIONS if realizations is None else realizations
    rows = []
    for p, sets in points.items():
        sc = build_scenario(load_config(profile, overrides=list(sets)).scenario)
        if (sc.config.channel.num_paths, sc.config.channel.rician_k_db,
                sc.config.ma.region_half_width_wavelengths) != tuple(p):  # fmt: skip
            raise ValueError(f"point {p.tag}: its overrides {list(sets)} configure another point")
        grid = position_grid_m(sc, step_m)
        per_bs = [shift_gains_db(sc, b, grid, realizations) for b in range(sc.num_a2g)]
        for name, gains in [
            *zip(sc.names[: sc.num_a2g], per_bs, strict=True),
            ("all", {k: np.concatenate([g[k] for g in per_bs]) for k in per_bs[0]}),
        ]:
            for kind, x in gains.items():
                q = np.quantile(x, QUANTILES)
                rows.append(
                    {
                        "num_paths": p.num_paths,
                        "rician_k_db": p.rician_k_db,
                        "region_wavelengths": p.region_wavelengths,
                        "bs": name,
                        "gain": kind,
                        "positions": len(x),
                        "q25_db": _db(q[0]),
                        "median_db": _db(q[1]),
                        "q75_db": _db(q[2]),
                        "q90_db": _db(q[3]),
                        "mean_db": _db(x.mean()),
                        "share_above_1db": float(np.mean(x > 1.0)),
                    }
                )
    return rows


def _db(value: float) -> float:
    """A gain statistic [dB] rounded to 1e-9 dB: below that it is roundoff, whose last digits
    (e.g. a mean of 2601 gains of 0 dB, ~1e-16) change with numpy's summation order between
    builds, and the committed table is compared byte for byte (``rebuild --check``)."""
    return round(float(value), 9) + 0.0  # + 0.0: no -0.0


_GAIN_WORDS = {
    "static": "static channel (the map's view; K does not enter)",
    "ergodic_map": "ergodic, the static channel's best shift",
    "ergodic_best": "ergodic, the best shift for the fading",
}


def write_static_gain(
    rows: Sequence[dict[str, Any]], out: Path, profile: str, step_m: float | None = None,
    realizations: int | None = None,
) -> list[Path]:  # fmt: skip
    """``static_gain.csv`` and ``static_gain.md`` of :func:`static_gain_rows` (its grid
    spacing and realizations, default :data:`GRID_STEP_M`, :data:`REALIZATIONS`)."""
    step_m = GRID_STEP_M if step_m is None else step_m
    realizations = REALIZATIONS if realizations is None else realizations
    out.mkdir(parents=True, exist_ok=True)
    keys = list(rows[0])
    written = [write_csv(out / "static_gain.csv", keys, [[r[k] for k in keys] for r in rows])]
    md = [
        f"# Static MA gain, profile {profile}",
        "",
        "The best rigid-body shift's beamforming gain `sigma_max^2` over the zero shift's "
        "(`sagin.phy.ma_gain`, eq. H^A2G), at every UAV position of a "
        f"{step_m:g} m grid over the area at the flight altitude, for each A2G BS and both "
        f"pooled ('all'); ergodic: the mean over {realizations} Rician realizations, the same "
        "for every shift. Quantiles over the positions [dB]; the last column is the share "
        "of positions where the shift gains more than 1 dB.",
        "",
        "| L | K [dB] | D [λ] | BS | gain | q25 [dB] | median [dB] | q75 [dB] | q90 [dB] | "
        "> 1 dB |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        md.append(
            f"| {r['num_paths']} | {r['rician_k_db']:g} | {r['region_wavelengths']:g} | "
            f"{r['bs']} | {_GAIN_WORDS[r['gain']]} | {r['q25_db']:.2f} | {r['median_db']:.2f} | "
            f"{r['q75_db']:.2f} | {r['q90_db']:.2f} | {100 * r['share_above_1db']:.0f} % |"
        )
    path = out / "static_gain.md"
    path.write_text("\n".join(md) + "\n")
    return [*written, path]


# ----------------------------------------------------------------------- paired gains


def channel_rows(records: Sequence[RunRecord], labels: Sequence[str]) -> list[dict[str, Any]]:
    """One row per point and method pair: the with-MA arm's gain over the without-MA arm,
    paired on the evaluation missions they share (each arm's SEE averaged over its seeds),
    mean and Student-t 95 % CI over missions [%]."""
    points = list(dict.fromkeys(pl[1] for lab in labels if (pl := parse_label(lab))))
    rows = []
    for p in points:
        for _kind, with_ma, without in PAIRS:
            if f"{with_ma}:{p.tag}" not in labels:
                continue
            a = per_mission_see(records, f"{with_ma}:{p.tag}")
            b = per_mission_see(records, f"{without}:{p.tag}")
            row: dict[str, Any] = {
                "num_paths": p.num_paths,
                "rician_k_db": p.rician_k_db,
                "region_wavelengths": p.region_wavelengths,
                "with_ma": with_ma,
                "without_ma": without,
                "seeds_with": _seeds(records, f"{with_ma}:{p.tag}"),
                "seeds_without": _seeds(records, f"{without}:{p.tag}"),
                "missions": 0,
                "see_with_bpj": math.nan,
                "see_without_bpj": math.nan,
                "paired_gain_pct": math.nan,
                "paired_gain_ci95_pct": math.nan,
            }
            if a is not None and b is not None:
                k = min(len(a), len(b))
                gain, ci = mean_ci95(a[:k] / b[:k] - 1.0)
                row.update(
                    missions=k,
                    see_with_bpj=float(a[:k].mean()),
                    see_without_bpj=float(b[:k].mean()),
                    paired_gain_pct=100 * gain,
                    paired_gain_ci95_pct=100 * ci,
                )
            rows.append(row)
    return rows


def _seeds(records: Sequence[RunRecord], label: str) -> int:
    return sum(r.spec.label == label and r.see_bpj is not None for r in records)


def write_channel(
    specs: Sequence[RunSpec],
    records: Sequence[RunRecord],
    profile: str,
    out: Path,
    figures: bool = True,
) -> list[Path]:
    """The study's results: the static gain at the points of ``specs`` (whether run or not),
    the paired gains (``channel.csv``, ``channel.md``) and the figure (``channel.png``)."""
    static = static_gain_rows(profile, point_overrides(specs))
    written = write_static_gain(static, out, profile)
    rows = channel_rows(records, [s.label for s in specs])
    keys = list(rows[0]) if rows else ["num_paths"]
    written.append(write_csv(out / "channel.csv", keys, [[r[k] for k in keys] for r in rows]))
    md = [
        f"# sweep-channel: the MA's gain against the channel's richness, profile {profile}",
        "",
        "With-MA over without-MA SEE on the true channel, paired on the evaluation missions "
        "both arms flew (each arm's SEE averaged over its seeds), mean and Student-t 95 % CI "
        "over missions; the static MA gain's median and IQR over the positions and both A2G "
        "BSs (`static_gain.md`).",
        "",
        "| L | K [dB] | D [λ] | static gain, median [IQR] [dB] | ergodic gain, map's shift "
        "[dB] | pair | seeds | missions | SEE with MA [bit/J] | SEE without [bit/J] | gain "
        "[%] |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]

    def stat(p: tuple[int, float, float], kind: str) -> str:
        r = next(s for s in static if (s["num_paths"], s["rician_k_db"], s["region_wavelengths"])
                 == p and s["bs"] == "all" and s["gain"] == kind)  # fmt: skip
        return f"{r['median_db']:.2f} [{r['q25_db']:.2f}, {r['q75_db']:.2f}]"

    for r in rows:
        p = (r["num_paths"], r["rician_k_db"], r["region_wavelengths"])
        have = r["missions"] > 0
        md.append(
            f"| {p[0]} | {p[1]:g} | {p[2]:g} | {stat(p, 'static')} | {stat(p, 'ergodic_map')} | "
            f"{display_name(r['with_ma'])} / {display_name(r['without_ma'])} | "
            f"{r['seeds_with']} / {r['seeds_without']} | {r['missions']} | "
            + (
                f"{r['see_with_bpj']:,.0f} | {r['see_without_bpj']:,.0f} | "
                # + 0.0 after rounding: no "-0.00" for a gain of -1e-16 (identical runs)
                f"{round(r['paired_gain_pct'], 2) + 0.0:+.2f} ± "
                f"{r['paired_gain_ci95_pct']:.2f} |"
                if have
                else "n/a | n/a | not run |"
            )
        )
    path = out / "channel.md"
    path.write_text("\n".join(md) + "\n")
    written.append(path)
    if figures:
        written.append(channel_figure(static, rows, out / "channel.png"))
    return written


def main(argv: list[str] | None = None) -> int:
    """``python -m sagin.experiments.channel``: the static MA gain of every point, no runs."""
    ap = argparse.ArgumentParser(prog="python -m sagin.experiments.channel",
                                 description=main.__doc__)  # fmt: skip
    ap.add_argument("--profile", default="swarm20", help="configuration profile")
    ap.add_argument("--out", required=True, help="folder of static_gain.* and channel.png")
    ap.add_argument("--step-m", type=float, default=GRID_STEP_M, help="position grid [m]")
    ap.add_argument("--realizations", type=int, default=REALIZATIONS)
    args = ap.parse_args(argv)
    half = half_aperture_wavelengths(args.profile)
    points = {p: p.overrides(half) for p in channel_points()}
    rows = static_gain_rows(args.profile, points, args.step_m, args.realizations)
    out = Path(args.out)
    for path in write_static_gain(rows, out, args.profile, args.step_m, args.realizations):
        print(path)
    print(channel_figure(rows, [], out / "channel.png"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
