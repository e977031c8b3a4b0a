"""Figures of a scenario and of an episode, as PNG files (the paper's Fig. fig_1UAV).

================================ ===============================================================
function                         figure
================================ ===============================================================
:func:`plot_scenario`            Fig. 1a: the area, GBS, ABS, Eve, UAV starts and goals, the
                                 coverage map (best single-UAV SNR and best BS at the flight
                                 altitude) and the satellites' sky tracks over the mission
:func:`plot_trajectories`        Fig. 1b: every UAV's path, segments coloured by serving link
:func:`plot_ma_positions`        Fig. 1c: one UAV's MA positions, nominal and optimized, in
                                 wavelengths, at one or more representative slots
:func:`render_episode`           all three for an environment's current episode
================================ ===============================================================

Every function takes the data it needs and a path, writes a PNG there (creating the folder)
and returns the path. Figures are built on :class:`matplotlib.figure.Figure` with the Agg
canvas, never through ``pyplot``: nothing is registered as an open figure, no display is
needed, and the caller's global backend is left alone.

The coverage map and the sky tracks are computed in :mod:`sagin.plots.coverage`.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple, cast

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.colors import BoundaryNorm, ListedColormap
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch, Rectangle
from numpy.typing import ArrayLike, NDArray

from sagin.phy.scenario import Scenario
from sagin.plots import style
from sagin.plots.coverage import coverage_map, sky_tracks_deg

if TYPE_CHECKING:
    from matplotlib.projections.polar import PolarAxes

    from sagin.env.swarm import SwarmEnv

__all__ = [
    "EpisodeFigures",
    "link_colors",
    "plot_ma_positions",
    "plot_scenario",
    "plot_trajectories",
    "render_episode",
]

_NO_LINK_COLOR = "0.6"
_A2G_COLORS = {  # by kind: the first of each is the paper's GBS and ABS
    "gbs": ("tab:blue", "navy", "cornflowerblue", "teal"),
    "abs": ("tab:orange", "saddlebrown", "goldenrod", "coral"),
}
_LEO_COLORS = ("tab:purple", "tab:pink", "tab:brown", "tab:olive", "tab:cyan", "tab:green")
_DPI = 120


class EpisodeFigures(NamedTuple):
    """Paths written by :func:`render_episode`."""

    scenario: Path
    trajectories: Path
    ma_positions: Path


# ----------------------------------------------------------------------------- data


def link_colors(scenario: Scenario) -> dict[int, str]:
    """Colour of each link index (``-1`` = no BS, then GBS, ABS, LEO1, ...)."""
    colors = {-1: _NO_LINK_COLOR}
    seen = {"gbs": 0, "abs": 0}
    for b, kind in enumerate(scenario.a2g_kinds):
        palette = _A2G_COLORS[kind]
        colors[b] = palette[seen[kind] % len(palette)]
        seen[kind] += 1
    first = scenario.first_satellite
    for b in range(first, scenario.num_bs):
        colors[b] = _LEO_COLORS[(b - first) % len(_LEO_COLORS)]
    return colors


# ----------------------------------------------------------------------------- checks


def _check_history(
    scenario: Scenario, history: Mapping[str, ArrayLike]
) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """``positions_m`` (n+1, U, 2) and ``links`` (n, U) of a :meth:`SwarmEnv.history`."""
    for key in ("positions_m", "links"):
        if key not in history:
            raise ValueError(f"history has no {key!r} (keys: {sorted(history)})")
    u = scenario.num_uavs
    pos = np.asarray(history["positions_m"], dtype=np.float64)
    if pos.ndim != 3 or pos.shape[1:] != (u, 2) or pos.shape[0] < 2:
        raise ValueError(
            f"history['positions_m'] must have shape (n+1, U, 2) with n >= 1 and U = {u}, "
            f"got {pos.shape}"
        )
    links = np.asarray(history["links"])
    n = pos.shape[0] - 1
    if links.shape != (n, u):
        raise ValueError(
            f"history['links'] must have shape (n, U) = ({n}, {u}) to match positions_m "
            f"{pos.shape}, got {links.shape}"
        )
    if not np.issubdtype(links.dtype, np.integer):
        raise ValueError(f"history['links'] must be integers, got dtype {links.dtype}")
    if np.any((links < -1) | (links >= scenario.num_bs)):
        raise ValueError(f"history['links'] must be in -1..{scenario.num_bs - 1}")
    if not np.all(np.isfinite(pos)):
        raise ValueError("history['positions_m'] must be finite")
    return pos, links.astype(np.int64)


def _check_ma(
    scenario: Scenario, value: ArrayLike | Sequence[ArrayLike], name: str, batched: bool
) -> NDArray[np.float64]:
    m = scenario.ma_nominal_m.shape[0]
    arr = np.asarray(value, dtype=np.float64)
    if batched and arr.ndim == 2:
        arr = arr[None]
    want = "(M, 2) or (K, M, 2)" if batched else "(M, 2)"
    if arr.ndim != (3 if batched else 2) or arr.shape[-2:] != (m, 2) or arr.size == 0:
        raise ValueError(f"{name} must have shape {want} with M = {m}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite")
    return arr


# ----------------------------------------------------------------------------- drawing


def _new_figure(width_in: float, height_in: float) -> Figure:
    fig = Figure(figsize=(width_in, height_in), dpi=_DPI, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Figure, path: str | os.PathLike[str]) -> Path:
    out = style.save(fig, path)  # the PNG (300 dpi) and a PDF beside it
    fig.clear()  # drop the artists now; the figure was never registered with pyplot
    return out


_LABEL_STYLE: dict[str, Any] = dict(
    textcoords="offset points",
    fontsize=9,
    fontweight="bold",
    zorder=6,
    bbox=dict(boxstyle="round,pad=0.15", fc="white", ec="none", alpha=0.7),
)


def _markers(ax: Axes, xy: ArrayLike, fmt: str, label: str, **style: Any) -> Line2D:
    """Unconnected markers with a black edge; the handle for a legend."""
    p = np.atleast_2d(np.asarray(xy, dtype=np.float64))
    style = {"mec": "k", "ls": "none", "zorder": 5, **style}
    return ax.plot(p[:, 0], p[:, 1], fmt, label=label, **style)[0]


def _draw_world(ax: Axes, scenario: Scenario) -> list[Any]:
    """Area outline, BSs (with boresight arrows), Eve, starts and goals; legend handles."""
    cfg = scenario.config
    a = cfg.area
    width_m, height_m = a.x_max_m - a.x_min_m, a.y_max_m - a.y_min_m
    ax.add_patch(Rectangle((a.x_min_m, a.y_min_m), width_m, height_m, fill=False, ec="k"))
    colors = link_colors(scenario)
    handles: list[Any] = []
    arrow_m = 0.08 * width_m
    markers = {"gbs": "^", "abs": "s"}
    for b, (bs_cfg, kind) in enumerate(zip(scenario.a2g_configs, scenario.a2g_kinds, strict=True)):
        fmt = markers[kind]
        x, y, z = scenario.a2g_positions_m[b]
        name = scenario.names[b]
        label = f"{name} ({z:.0f} m)"
        handles.append(_markers(ax, (x, y), fmt, label, ms=11, mfc=colors[b], mew=1.2))
        az = np.radians(bs_cfg.boresight_azimuth_deg)  # counter-clockwise from east
        tip = (x + arrow_m * np.cos(az), y + arrow_m * np.sin(az))
        ax.annotate("", tip, (x, y), arrowprops=dict(arrowstyle="->", lw=1.2), zorder=5)
        ax.annotate(  # on the side away from the boresight arrow
            name,
            (x, y),
            xytext=(-14 * np.cos(az), -14 * np.sin(az)),
            ha="right" if np.cos(az) > 0 else "left",
            va="top" if np.sin(az) > 0 else "bottom",
            **_LABEL_STYLE,
        )
    handles.append(
        Line2D(
            [],
            [],
            ls="none",
            marker=r"$\rightarrow$",
            ms=12,
            color="k",
            label="BS boresight (antenna array broadside)",
        )
    )
    for e, eve in enumerate(scenario.eve_positions_m):
        name = "Eve" if scenario.num_eves == 1 else f"Eve {e + 1}"
        label = f"{name} ({eve[2]:.1f} m)"
        handles.append(_markers(ax, eve[:2], "X", label, ms=11, mfc="tab:red"))
        ax.annotate(name, (eve[0], eve[1]), xytext=(7, -12), color="tab:red", **_LABEL_STYLE)
    ms = 6 if scenario.num_uavs <= 30 else 3
    handles.append(_markers(ax, scenario.starts_m, "o", "UAV start", ms=ms, mfc="white", zorder=4))
    handles.append(
        _markers(ax, scenario.goals_m, "*", "UAV goal", ms=ms + 3, mfc="gold", mew=0.6, zorder=4)
    )
    pad = 0.03 * width_m
    ax.set_xlim(a.x_min_m - pad, a.x_max_m + pad)
    ax.set_ylim(a.y_min_m - pad, a.y_max_m + pad)
    ax.set_aspect("equal")
    ax.set_xlabel("x (east) [m]")
    ax.set_ylabel("y (north) [m]")
    return handles


def plot_scenario(
    scenario: Scenario,
    path: str | os.PathLike[str],
    slot: int = 0,
    grid_points_per_axis: int = 101,
) -> Path:
    """Fig. 1a: the scenario, its coverage map at slot instant ``slot`` and the sky tracks.

    Three panels: the best single-UAV SNR over the BSs [dB] with the best-BS boundaries; which
    BS is best (with its share of the area); the satellites' azimuth/elevation over the
    mission (polar, zenith at the centre), the ``slot`` instant marked.

    :param slot: slot instant ``0 .. N`` of the satellite positions in the coverage map.
    :param grid_points_per_axis: resolution of the coverage grid along each axis.
    """
    cov = coverage_map(scenario, slot, grid_points_per_axis)
    a = scenario.config.area
    colors = link_colors(scenario)
    names = scenario.names
    extent = (a.x_min_m, a.x_max_m, a.y_min_m, a.y_max_m)
    fig = _new_figure(17.0, 7.0)
    ax_snr = fig.add_subplot(1, 3, 1)
    ax_bs = fig.add_subplot(1, 3, 2)
    ax_sky = cast("PolarAxes", fig.add_subplot(1, 3, 3, projection="polar"))

    best_db = cov.best_snr_db
    im = ax_snr.imshow(best_db, origin="lower", extent=extent, cmap="viridis", aspect="equal")
    best = cov.best_bs
    cbar = fig.colorbar(im, ax=ax_snr, shrink=0.7, pad=0.02)
    cbar.set_label(r"best single-UAV SNR $\max_b\,\sigma_{\max}^2 P_b/\sigma^2$ [dB]")
    handles = _draw_world(ax_snr, scenario)
    ax_snr.set_title(f"Coverage at H = {scenario.uav_altitude_m:.0f} m, slot {slot}")

    cmap = ListedColormap([colors[b] for b in range(scenario.num_bs)])
    norm = BoundaryNorm(np.arange(scenario.num_bs + 1) - 0.5, scenario.num_bs)
    ax_bs.imshow(best, origin="lower", extent=extent, cmap=cmap, norm=norm, alpha=0.75)
    _draw_world(ax_bs, scenario)
    share = np.bincount(best.ravel(), minlength=scenario.num_bs) / best.size
    region_handles = [
        Patch(fc=colors[b], alpha=0.75, label=f"best: {names[b]} ({100 * share[b]:.1f} % of area)")
        for b in range(scenario.num_bs)
    ]
    ax_bs.legend(handles=region_handles, loc="lower right", fontsize=8, framealpha=0.85)
    ax_bs.set_title("Best BS by single-UAV SNR")

    _draw_sky_tracks(ax_sky, scenario, slot, colors)
    fig.legend(handles=handles, loc="outside lower center", ncol=len(handles), fontsize=9)
    return _save(fig, path)


def _draw_sky_tracks(
    ax_sky: PolarAxes, scenario: Scenario, slot: int, colors: Mapping[int, str]
) -> None:
    """The satellites' azimuth/elevation over the mission on a polar axis (zenith at the
    centre), the ``slot`` instant and the elevation mask marked."""
    names = scenario.names
    az, el = sky_tracks_deg(scenario)
    ax_sky.set_theta_zero_location("N")
    ax_sky.set_theta_direction(-1)
    for s in range(az.shape[0]):
        b = scenario.first_satellite + s
        th, r = np.radians(az[s]), 90.0 - el[s]
        ax_sky.plot(th, r, "-", color=colors[b], lw=2.5, label=names[b])
        ax_sky.plot(th[0], r[0], "o", color=colors[b], ms=6)
        ax_sky.plot(th[-1], r[-1], ">", color=colors[b], ms=7)
        ax_sky.plot(th[slot], r[slot], "o", mfc="none", mec="k", ms=11, mew=1.5)
        ax_sky.annotate(
            f"{names[b]}\n{el[s, 0]:.0f}° → {el[s, -1]:.0f}°",
            (th[-1], r[-1]),
            xytext=(6, -4),
            textcoords="offset points",
            fontsize=8,
            color=colors[b],
        )
    min_el = scenario.config.leo.min_elevation_deg
    ring = np.linspace(0, 2 * np.pi, 361)
    ax_sky.plot(ring, np.full_like(ring, 90.0 - min_el), "k--", lw=0.8)
    ax_sky.set_rlim(0, 90)
    ax_sky.set_rticks([0, 30, 60, 90 - min_el])
    ax_sky.set_yticklabels(["90°", "60°", "30°", f"{min_el:g}° mask"], fontsize=8)
    ax_sky.set_rlabel_position(157.5)
    ax_sky.set_thetagrids(
        np.arange(0, 360, 45), ["N", "NE", "E", "SE", "S", "SW", "W", "NW"], fontsize=9
    )
    mission = scenario.config.mission
    ax_sky.set_title(
        f"LEO sky tracks over {mission.num_slots * mission.slot_s:g} s from "
        f"{mission.epoch_utc} UTC\n(elevation; o start, > end, ◯ slot {slot})",
        fontsize=10,
        pad=14,
    )


def plot_trajectories(
    scenario: Scenario,
    history: Mapping[str, ArrayLike],
    path: str | os.PathLike[str],
    title: str | None = None,
    slot_every: int = 10,
) -> Path:
    """Fig. 1b: every UAV's path, each slot's segment coloured by the link serving it.

    Each UAV is labelled by its index at its start and its end; a dot marks every slot
    instant and a diamond every ``slot_every``-th (numbered along UAV 0's path).

    :param history: :meth:`sagin.env.SwarmEnv.history` (``positions_m`` (n+1, U, 2) [m] and
        ``links`` (n, U); segment ``k -> k+1`` is drawn in the colour of ``links[k]``).
    :param title: e.g. the method and the mission seed (default: the swarm and slot counts).
    """
    if slot_every < 1:
        raise ValueError(f"slot_every must be >= 1, got {slot_every}")
    pos, links = _check_history(scenario, history)
    n, u = links.shape
    colors = link_colors(scenario)
    seg = np.stack([pos[:-1], pos[1:]], axis=2)  # (n, U, 2 ends, 2)
    seg = np.swapaxes(seg, 0, 1).reshape(u * n, 2, 2)
    seg_links = links.T.reshape(-1)
    fig = _new_figure(8.0, 8.5)
    ax = fig.add_subplot(1, 1, 1)
    lw = 2.2 if u <= 30 else 1.2
    # The ignore: matplotlib takes any sequence of lines, and an (n, 2, 2) array is one, but its
    # stubs say typing.Sequence, which ndarray is not.
    lc = LineCollection(
        seg,  # type: ignore[arg-type]
        colors=[colors[int(b)] for b in seg_links],
        linewidths=lw,
        linestyles=["dotted" if b < 0 else "solid" for b in seg_links],
        capstyle="round",
        zorder=3,
    )
    ax.add_collection(lc)
    handles = _draw_world(ax, scenario)
    ax.plot(pos[:, :, 0].ravel(), pos[:, :, 1].ravel(), ".", ms=2.0, color="0.25", zorder=4)
    every = np.arange(slot_every, n + 1, slot_every)
    ax.plot(pos[every, :, 0].ravel(), pos[every, :, 1].ravel(), "D", ms=4.5,
                      mfc="none", mec="k", mew=0.8, zorder=4)  # fmt: skip
    for k in every:
        ax.annotate(f"slot {k}", pos[k, 0], xytext=(4, -9), textcoords="offset points",
                    fontsize=6, color="0.2")  # fmt: skip
    if u <= 30:
        for i in range(u):
            ax.annotate(str(i), pos[0, i], xytext=(-12, 0), textcoords="offset points",
                        fontsize=7, ha="right", va="center")  # fmt: skip
            ax.annotate(str(i), pos[-1, i], xytext=(8, 0), textcoords="offset points",
                        fontsize=7, ha="left", va="center")  # fmt: skip
    _link_legend(ax, scenario, links, colors, slot_every)
    fig.legend(handles=handles, loc="outside upper center", ncol=len(handles), fontsize=8)
    ax.set_title(title or f"Trajectories of {u} UAVs over {n} slots", fontsize=11)
    return _save(fig, path)


def _link_legend(
    ax: Axes,
    scenario: Scenario,
    links: NDArray[np.int64],
    colors: Mapping[int, str],
    slot_every: int,
) -> None:
    """The legend of :func:`plot_trajectories` below its axes: each link's colour and share of
    the UAV-slots, and the slot markers."""
    used = np.bincount(links.ravel() + 1, minlength=scenario.num_bs + 1) / links.size
    link_handles = [
        Line2D(
            [],
            [],
            color=colors[b],
            lw=2.5,
            ls="dotted" if b < 0 else "solid",
            label=f"{'none' if b < 0 else scenario.names[b]} ({100 * used[b + 1]:.0f} %)",
        )
        for b in range(-1, scenario.num_bs)
    ]
    link_handles.append(
        Line2D(
            [],
            [],
            ls="none",
            marker="D",
            ms=4.5,
            mfc="none",
            mec="k",
            mew=0.8,
            label=f"every {slot_every}th slot (dots: each slot)",
        )
    )
    ax.legend(
        handles=link_handles,
        title="serving link (share of UAV-slots)",
        loc="upper center",
        bbox_to_anchor=(0.5, -0.08),
        fontsize=8,
        title_fontsize=8,
        ncol=3,
    )


def plot_ma_positions(
    scenario: Scenario,
    ma_before_m: ArrayLike,
    ma_after_m: ArrayLike | Sequence[ArrayLike],
    path: str | os.PathLike[str],
    labels: Sequence[str] | None = None,
    uav: int | None = None,
) -> Path:
    """Fig. 1c: MA positions before (nominal) and after optimization, in wavelengths.

    One panel per configuration in ``ma_after_m``: the movable region ``[-D, D]^2``, the
    per-antenna candidate grid, the rigid-body shift candidates (array centre), the nominal
    and optimized antenna positions and the shift of the array centre.

    :param ma_before_m: (M, 2) positions before optimization (usually the nominal) [m].
    :param ma_after_m: (M, 2), (K, M, 2) or a list of K (M, 2) optimized positions [m], e.g.
        at K representative slots.
    :param labels: K panel titles (default ``configuration 1..K``).
    :param uav: the UAV's index, for the title.
    """
    before = _check_ma(scenario, ma_before_m, "ma_before_m", batched=False)
    after = _check_ma(scenario, ma_after_m, "ma_after_m", batched=True)
    k = after.shape[0]
    if labels is None:
        labels = [f"configuration {i + 1}" for i in range(k)] if k > 1 else ["optimized"]
    if len(labels) != k:
        raise ValueError(f"labels must have one entry per configuration ({k}), got {len(labels)}")
    wl = scenario.ma_wavelength_m
    d = scenario.ma_region_half_width_m / wl
    grid = scenario.ma_grid_m / wl
    centres = (scenario.ma_nominal_m.mean(0) + scenario.ma_shifts_m) / wl
    cols = min(k, 4)
    rows = -(-k // cols)
    fig = _new_figure(3.6 * cols + 0.4, 3.8 * rows + 0.9)
    handles: list[Any] = []
    for i in range(k):
        ax = fig.add_subplot(rows, cols, i + 1)
        ax.add_patch(Rectangle((-d, -d), 2 * d, 2 * d, fc="0.95", ec="k", lw=1.0, zorder=0))
        b, r = before / wl, after[i] / wl
        panel_handles = [
            _markers(ax, grid, "+", "candidate grid", mec="0.55", ms=5, zorder=1),
            _markers(ax, centres, "s", "shift candidates (array centre)", mfc="none",
                     mec="tab:cyan", ms=5, zorder=1),
            _markers(ax, b, "o", "before (nominal)", mfc="none", ms=9, mew=1.5, zorder=2),
            _markers(ax, r, "o", "after", mfc="tab:red", ms=8, alpha=0.9, zorder=3),
        ]  # fmt: skip
        for m, (x, y) in enumerate(r):
            ax.annotate(str(m + 1), (x, y), xytext=(5, 5), textcoords="offset points", fontsize=7)
        c0, c1 = b.mean(0), r.mean(0)
        if np.linalg.norm(c1 - c0) > 1e-9:
            arrow = dict(
                arrowstyle="-|>", color="k", lw=0.8, mutation_scale=12, shrinkA=0, shrinkB=0
            )
            ax.annotate("", c1, c0, zorder=4, arrowprops=arrow)
        shift = c1 - c0
        ax.set_title(f"{labels[i]}\nshift ({shift[0]:+.2f}, {shift[1]:+.2f}) λ", fontsize=9)
        ax.set_xlim(-d - 0.5, d + 0.5)
        ax.set_ylim(-d - 0.5, d + 0.5)
        ax.set_aspect("equal")
        ax.set_xlabel("x [λ]")
        if i % cols == 0:
            ax.set_ylabel("y [λ]")
        if i == 0:
            handles = panel_handles
    who = f" of UAV {uav}" if uav is not None else ""
    fig.suptitle(
        f"MA positions{who}: movable region [-{d:g}λ, {d:g}λ]², λ = {1e3 * wl:.1f} mm",
        fontsize=11,
    )
    fig.legend(handles=handles, loc="outside lower center", ncol=4, fontsize=8)
    return _save(fig, path)


def render_episode(
    env: SwarmEnv,
    out_dir: str | os.PathLike[str],
    uav: int = 0,
    num_ma_slots: int = 4,
    slot: int = 0,
    grid_points_per_axis: int = 101,
) -> EpisodeFigures:
    """All three figures of ``env``'s current episode (a :class:`~sagin.env.SwarmEnv`).

    Writes ``scenario.png``, ``trajectories.png`` and ``ma_positions.png`` in ``out_dir``. The
    MA figure shows UAV ``uav`` at ``num_ma_slots`` slots spread evenly over the episode so far
    (the paper shows four), against its configuration at reset.

    :param slot: slot instant of the coverage map.
    """
    scenario = env.scenario
    try:
        history = env.history()
    except AttributeError:
        raise ValueError("the environment has no episode: call reset() and step()") from None
    if not 0 <= uav < scenario.num_uavs:
        raise ValueError(f"uav must be in 0..{scenario.num_uavs - 1}, got {uav}")
    if num_ma_slots < 1:
        raise ValueError(f"num_ma_slots must be >= 1, got {num_ma_slots}")
    ma = np.asarray(history["ma_positions_m"])
    n = ma.shape[0] - 1
    if n < 1:
        raise ValueError("the episode has no steps yet: step() the environment first")
    out = Path(out_dir)
    slots = np.unique(np.round(np.linspace(1, n, min(num_ma_slots, n))).astype(int))
    return EpisodeFigures(
        plot_scenario(scenario, out / "scenario.png", slot, grid_points_per_axis),
        plot_trajectories(scenario, history, out / "trajectories.png"),
        plot_ma_positions(
            scenario,
            ma[0, uav],
            ma[slots, uav],
            out / "ma_positions.png",
            labels=[f"slot {s}" for s in slots],
            uav=uav,
        ),
    )
