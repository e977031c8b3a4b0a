"""The static world of one scenario (Sec. II-A, V-A): base stations, Eve, scatterers, satellites.

A :class:`Scenario` is built once from a :class:`~sagin.config.ScenarioConfig` and holds every
array the channel model needs, batch-first, in SI units. Base stations are indexed: first the
``A`` A2G stations, the GBSs then the ABSs (``b < Scenario.num_a2g``), then the ``S`` LEO
satellites (``b >= Scenario.first_satellite``); a link choice of ``-1`` means "no BS" (eq.
association_unique allows a zero sum). The paper's scenario has one GBS and one ABS, so there
``b = 0`` (GBS), ``b = 1`` (ABS), ``b = 2 .. 1+S`` (satellites): :data:`GBS`, :data:`ABS`,
:data:`LEO0` name those indices; code that works for any scenario uses the scenario's own
(:attr:`Scenario.a2g_kinds`, :attr:`Scenario.num_a2g`, :attr:`Scenario.eavesdropped`).

UAV start and goal layout (paper silent, ``docs/MODEL.md``): the UAVs start on a north-south
line ``edge_margin_m`` inside the west edge, evenly spaced, and each flies to the point at the
same ``y`` on the matching line inside the east edge.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from sagin.config import ScenarioConfig, TerrestrialBSConfig, to_dict
from sagin.config.scenario import RANDOM_LAYOUT_GAP
from sagin.phy import arrays
from sagin.phy.blockage import new_blockers_m
from sagin.phy.ephemeris import ecef_to_enu_m, scenario_ephemeris_enu_m
from sagin.phy.units import dbm_to_w, linear_to_db, wavelength_m

__all__ = [
    "ABS",
    "GBS",
    "LEO0",
    "Scenario",
    "build_scenario",
    "changed_scatterers_m",
    "scenario_hash",
]

GBS = 0
"""Index of the (first) ground base station."""
ABS = 1
"""Index of the aerial base station in the paper's scenario (one GBS)."""
LEO0 = 2
"""Index of the first LEO satellite in the paper's scenario (one GBS, one ABS)."""


_NO_BLOCKERS = np.zeros((0, 4))
_NO_BLOCKERS.setflags(write=False)


def scenario_hash(cfg: ScenarioConfig) -> str:
    """A stable SHA-256 (hex, 16 chars) of the scenario configuration, for caches and files."""
    text = json.dumps(to_dict(cfg), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def noise_power_w(psd_dbm_hz: float, bandwidth_hz: float, noise_figure_db: float) -> float:
    """Receiver noise power ``sigma^2 = N0 B NF`` [W]."""
    return float(dbm_to_w(psd_dbm_hz + float(linear_to_db(bandwidth_hz)) + noise_figure_db))


@dataclass(frozen=True, eq=False)
class Scenario:
    """Everything static about one scenario; arrays are read-only.

    Shapes: ``B = A + S`` base stations (``A`` A2G, ``S`` satellites), ``L`` paths, ``K_b`` BS
    elements, ``K_u`` UAV ULA elements, ``M`` movable antennas, ``N`` slots, ``U`` UAVs, ``E``
    eavesdroppers, ``G`` eavesdropped (GBS) links.
    """

    config: ScenarioConfig
    names: tuple[str, ...]
    """(B,) display names: GBS, ABS, LEO1, ... (GBS1, GBS2, ... where there are several)."""
    a2g_kinds: tuple[str, ...]
    """(A,) ``"gbs"`` or ``"abs"`` of each A2G station, in index order."""
    a2g_configs: tuple[TerrestrialBSConfig, ...]
    """(A,) each A2G station's configuration."""
    carrier_hz: NDArray[np.float64]
    """(B,) carrier frequencies [Hz]."""
    wavelength_m: NDArray[np.float64]
    """(B,) carrier wavelengths [m]."""
    tx_power_w: NDArray[np.float64]
    """(B,) total transmit powers [W]."""
    capacity: NDArray[np.int64]
    """(B,) connectivity capacities C_b^max."""
    a2g_positions_m: NDArray[np.float64]
    """(A, 3) A2G array reference points [m]."""
    a2g_elements_m: tuple[NDArray[np.float64], ...]
    """(A,) A2G element offsets, each (K_b, 3) [m]."""
    scatterers_m: NDArray[np.float64]
    """(A, L-1, 3) static scatterers of the A2G links [m]: the world the true channel sees."""
    mapped_scatterers_m: NDArray[np.float64]
    """(A, L-1, 3) the scatterers when the channel knowledge map was measured: ``scatterers_m``
    unless the world changed since (``scenario.world_change``, :func:`changed_scatterers_m`)."""
    blockers_m: NDArray[np.float64]
    """(n, 4) blockers ``(x, y, radius, height)`` [m] the true channel's direct paths see
    (``scenario.world_change.new_blockers``, :mod:`sagin.phy.blockage`); (0, 4) in the
    paper's world."""
    mapped_blockers_m: NDArray[np.float64]
    """(n, 4) the blockers when the map was measured: none, unless it was measured again
    after the change (``world_change.remap``)."""
    sat_positions_m: NDArray[np.float64]
    """(S, N+1, 3) satellite positions at the slot instants, local ENU [m]."""
    sat_elements_m: NDArray[np.float64]
    """(S, N+1, K_s, 3) nadir-pointing satellite UPA element offsets [m]."""
    eve_positions_m: NDArray[np.float64]
    """(E, 3) the Eves' known positions q_e [m]."""
    uav_ula_m: NDArray[np.float64]
    """(K_u, 3) upper ULA element offsets (A2S links) [m]."""
    ma_wavelength_m: float
    """Reference wavelength that sizes the MA region and spacings [m]."""
    ma_nominal_m: NDArray[np.float64]
    """(M, 2) nominal MA positions r_bar_m [m]."""
    ma_shifts_m: NDArray[np.float64]
    """(N_sh, 2) rigid-body shifts Delta r_i [m]."""
    ma_grid_m: NDArray[np.float64]
    """(n^2, 2) per-antenna candidate grid [m]."""
    ma_region_half_width_m: float
    """D, half-width of the movable region [m]."""
    ma_min_spacing_m: float
    """d~_min, minimum MA spacing [m]."""
    starts_m: NDArray[np.float64]
    """(U, 2) initial horizontal positions q_u^ini [m]."""
    goals_m: NDArray[np.float64]
    """(U, 2) final horizontal positions q_u^fin [m]."""
    uav_noise_w: float
    """sigma^2 at a UAV receiver over its bandwidth [W]."""
    eve_noises_w: NDArray[np.float64]
    """(E,) sigma_e^2 at each Eve over the same bandwidth [W]."""
    hash: str
    """:func:`scenario_hash` of ``config``."""

    @property
    def num_bs(self) -> int:
        """B, the number of base stations (A2G stations and satellites)."""
        return len(self.names)

    def as_mapped(self) -> Scenario:
        """This scenario in the world the channel knowledge map was measured in (its
        scatterers ``mapped_scatterers_m`` and blockers ``mapped_blockers_m``): itself unless
        the world changed since."""
        if (
            self.mapped_scatterers_m is self.scatterers_m
            and self.mapped_blockers_m is self.blockers_m
        ):
            return self
        return dataclasses.replace(
            self, scatterers_m=self.mapped_scatterers_m, blockers_m=self.mapped_blockers_m
        )

    @property
    def num_a2g(self) -> int:
        """A, the number of A2G base stations (GBSs and ABSs); satellites follow them."""
        return len(self.a2g_kinds)

    @property
    def first_satellite(self) -> int:
        """Index of the first LEO satellite (``A``)."""
        return len(self.a2g_kinds)

    @property
    def eavesdropped(self) -> tuple[int, ...]:
        """(G,) the BSs whose downlink the Eves overhear: every GBS (Sec. II-C: Eve on the GBS
        band; the ABS and the satellites are not eavesdropped)."""
        return tuple(b for b, kind in enumerate(self.a2g_kinds) if kind == "gbs")

    @property
    def num_eves(self) -> int:
        """E, the number of eavesdroppers."""
        return int(self.eve_positions_m.shape[0])

    @property
    def eve_position_m(self) -> NDArray[np.float64]:
        """(3,) the first Eve's position (the paper's single Eve) [m]."""
        return self.eve_positions_m[0]

    @property
    def eve_noise_w(self) -> float:
        """sigma_e^2 of the first Eve (the paper's single Eve) [W]."""
        return float(self.eve_noises_w[0])

    @property
    def num_uavs(self) -> int:
        """U."""
        return self.config.uav.count

    @property
    def uav_altitude_m(self) -> float:
        """H, the common flight altitude [m]."""
        return self.config.uav.altitude_m

    def uav_positions_3d(self, positions_2d_m: NDArray[np.float64]) -> NDArray[np.float64]:
        """Lift (..., 2) horizontal positions to (..., 3) at the flight altitude [m]."""
        p = np.asarray(positions_2d_m, dtype=np.float64)
        return np.concatenate([p, np.full((*p.shape[:-1], 1), self.uav_altitude_m)], -1)


def _ma_reference_wavelength_m(cfg: ScenarioConfig) -> float:
    """The wavelength sizing the MA region (``ma.reference``; the first GBS's and ABS's)."""
    wl_gbs = float(wavelength_m(cfg.gbs.carrier_hz))
    wl_abs = float(wavelength_m(cfg.abs.carrier_hz))
    return {"gbs": wl_gbs, "abs": wl_abs, "longest_a2g": max(wl_gbs, wl_abs)}[cfg.ma.reference]


def _start_goal_layout(cfg: ScenarioConfig) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    a, u = cfg.area, cfg.uav
    lo, hi = a.y_min_m + u.edge_margin_m, a.y_max_m - u.edge_margin_m
    y = np.linspace(lo, hi, u.count) if u.count > 1 else np.array([(lo + hi) / 2])
    starts = np.stack([np.full(u.count, a.x_min_m + u.edge_margin_m), y], -1)
    goals = np.stack([np.full(u.count, a.x_max_m - u.edge_margin_m), y], -1)
    return starts, goals


def random_start_goal_layout(
    cfg: ScenarioConfig, rng: np.random.Generator
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """One mission's ``(starts, goals)``, each (U, 2) [m], for ``mission.layout: random``.

    The swarm crosses the area in one of four directions (west to east, east to west, south to
    north, north to south), drawn uniformly. Starts lie on the line ``edge_margin_m`` inside
    the start edge, goals on the same line inside the opposite edge; along each line the U
    positions are uniform in ``[margin, side - margin]`` at least ``RANDOM_LAYOUT_GAP d_min``
    apart, and the k-th start (in order along the line) flies to the k-th goal, so no two
    straight start-goal lines cross.

    The configuration's validation guarantees that the swarm fits an edge at that spacing and
    that every start-goal distance can be flown.
    """
    a, u = cfg.area, cfg.uav
    m, n = u.edge_margin_m, u.count
    gap = RANDOM_LAYOUT_GAP * u.min_separation_m
    direction = int(rng.integers(4))  # 0: W->E, 1: E->W, 2: S->N, 3: N->S
    if direction < 2:
        along, across = (a.y_min_m + m, a.y_max_m - m), (a.x_min_m + m, a.x_max_m - m)
    else:
        along, across = (a.x_min_m + m, a.x_max_m - m), (a.y_min_m + m, a.y_max_m - m)
    span = along[1] - along[0] - (n - 1) * gap

    def spaced() -> NDArray[np.float64]:
        return along[0] + np.sort(rng.uniform(0.0, span, n)) + gap * np.arange(n)

    first, last = (across[0], across[1]) if direction % 2 == 0 else (across[1], across[0])
    s_along, g_along = spaced(), spaced()
    starts = np.stack([np.full(n, first), s_along], -1)
    goals = np.stack([np.full(n, last), g_along], -1)
    if direction >= 2:  # the lines run along x: swap the coordinates
        starts, goals = starts[:, ::-1].copy(), goals[:, ::-1].copy()
    for arr in (starts, goals):
        arr.setflags(write=False)
    return starts, goals


def _scatterers_m(cfg: ScenarioConfig) -> NDArray[np.float64]:
    """Static single-bounce scatterers (A, L-1, 3), seeded by ``cfg.seed`` (paper silent,
    MODEL.md).

    The first GBS's and ABS's come from one stream (as they always have); every further
    station's from its own, so adding a station moves none of the others' scatterers.
    """
    n = cfg.channel.num_paths - 1
    a = cfg.area
    lo, hi = cfg.channel.scatterer_height_m

    def draw(key: list[int], count: int) -> NDArray[np.float64]:
        rng = np.random.default_rng(np.random.SeedSequence([cfg.seed, 0x5CA7, *key]))
        xy = rng.uniform([a.x_min_m, a.y_min_m], [a.x_max_m, a.y_max_m], size=(count, n, 2))
        z = rng.uniform(lo, hi, size=(count, n, 1))
        return np.concatenate([xy, z], -1)

    first = draw([], 2)  # [first GBS, first ABS]
    extra_gbs = [draw([1, i], 1) for i in range(len(cfg.extra_gbs))]
    extra_abs = [draw([2, i], 1) for i in range(len(cfg.extra_abs))]
    return np.concatenate([first[:1], *extra_gbs, first[1:], *extra_abs])


def changed_scatterers_m(mapped_m: NDArray[np.float64], cfg: ScenarioConfig) -> NDArray[np.float64]:
    """The scatterers after the world changed (``cfg.world_change``; MODEL.md, "A map that
    ages"): of the ``A (L-1)`` scatterers of ``mapped_m``, the nearest whole number to
    ``moved_fraction`` of them, chosen at random, either moved ``displacement_m``
    horizontally in a uniform random direction or (``displacement_m = 0``) redrawn as
    :func:`_scatterers_m` draws them. ``mapped_m`` itself (the same array) when none moves.
    Seeded by the world's seed and the change's own.
    """
    wc = cfg.world_change
    flat = mapped_m.reshape(-1, 3)
    count = round(wc.moved_fraction * len(flat))
    if count == 0:
        return mapped_m
    rng = np.random.default_rng(np.random.SeedSequence([cfg.seed, 0xA6E, wc.seed]))
    moved = rng.choice(len(flat), size=count, replace=False)
    out = flat.copy()
    if wc.displacement_m > 0:
        phi = rng.uniform(0.0, 2.0 * np.pi, count)
        out[moved, 0] += wc.displacement_m * np.cos(phi)
        out[moved, 1] += wc.displacement_m * np.sin(phi)
    else:
        a = cfg.area
        lo, hi = cfg.channel.scatterer_height_m
        out[moved, :2] = rng.uniform([a.x_min_m, a.y_min_m], [a.x_max_m, a.y_max_m], (count, 2))
        out[moved, 2] = rng.uniform(lo, hi, count)
    return out.reshape(mapped_m.shape)


def _names(kinds: list[str], num_satellites: int) -> tuple[str, ...]:
    """GBS, ABS, LEO1, ...: a number after GBS or ABS only where there are several."""
    out = []
    for kind in ("gbs", "abs"):
        count = kinds.count(kind)
        out += [kind.upper() if count == 1 else f"{kind.upper()}{i + 1}" for i in range(count)]
    return (*out, *(f"LEO{i + 1}" for i in range(num_satellites)))


def build_scenario(cfg: ScenarioConfig) -> Scenario:
    """Build the static world of ``cfg`` (propagates the satellites, draws the scatterers)."""
    s = cfg.leo.count
    stations = [bs for _key, bs in cfg.a2g_stations()]
    kinds = ["gbs"] * (1 + len(cfg.extra_gbs)) + ["abs"] * (1 + len(cfg.extra_abs))
    first_sat = len(stations)
    names = _names(kinds, s)
    carrier = np.array([bs.carrier_hz for bs in stations] + [cfg.leo.carrier_hz] * s)
    wl = wavelength_m(carrier)
    power = dbm_to_w(np.array([bs.tx_power_dbm for bs in stations] + [cfg.leo.tx_power_dbm] * s))
    capacity = np.array([bs.capacity for bs in stations] + [cfg.leo.capacity] * s, np.int64)

    a2g_elements = tuple(
        arrays.tilted_upa_positions_m(
            bs.array_shape,
            bs.spacing_wavelengths * wl[i],
            math.radians(bs.boresight_azimuth_deg),
            math.radians(bs.tilt_deg),
        )
        for i, bs in enumerate(stations)
    )
    sat_pos = scenario_ephemeris_enu_m(cfg)
    earth_centre = ecef_to_enu_m(
        np.zeros(3), cfg.area.latitude_deg, cfg.area.longitude_deg, cfg.area.altitude_m
    )
    nadir = arrays.unit(earth_centre - sat_pos)
    sat_elements = arrays.nadir_upa_positions_m(
        cfg.leo.array_shape, cfg.leo.spacing_wavelengths * float(wl[first_sat]), nadir
    )
    ula = arrays.ula_positions_m(
        cfg.uav.ula_elements, cfg.uav.ula_spacing_wavelengths * float(wl[first_sat])
    )

    ma_wl = _ma_reference_wavelength_m(cfg)
    starts, goals = _start_goal_layout(cfg)
    psd = cfg.channel.noise_psd_dbm_hz
    eves = cfg.eavesdroppers()
    mapped = _scatterers_m(cfg)
    changed = changed_scatterers_m(mapped, cfg)
    blockers = new_blockers_m(cfg) if cfg.world_change.new_blockers else _NO_BLOCKERS
    scen = Scenario(
        config=cfg,
        names=names,
        a2g_kinds=tuple(kinds),
        a2g_configs=tuple(stations),
        carrier_hz=carrier,
        wavelength_m=wl,
        tx_power_w=power,
        capacity=capacity,
        a2g_positions_m=np.array([bs.position_m for bs in stations], dtype=np.float64),
        a2g_elements_m=a2g_elements,
        scatterers_m=changed,
        mapped_scatterers_m=changed if cfg.world_change.remap else mapped,
        blockers_m=blockers,
        mapped_blockers_m=blockers if cfg.world_change.remap else _NO_BLOCKERS,
        sat_positions_m=sat_pos,
        sat_elements_m=sat_elements,
        eve_positions_m=np.array([e.position_m for _k, e in eves], dtype=np.float64),
        uav_ula_m=ula,
        ma_wavelength_m=ma_wl,
        ma_nominal_m=arrays.nominal_ma_positions_m(cfg.ma, ma_wl),
        ma_shifts_m=arrays.rigid_body_shifts_m(cfg.ma, ma_wl),
        ma_grid_m=arrays.ma_candidate_grid_m(cfg.ma, ma_wl),
        ma_region_half_width_m=cfg.ma.region_half_width_wavelengths * ma_wl,
        ma_min_spacing_m=cfg.ma.min_spacing_wavelengths * ma_wl,
        starts_m=starts,
        goals_m=goals,
        uav_noise_w=noise_power_w(psd, cfg.uav.bandwidth_hz, cfg.uav.noise_figure_db),
        eve_noises_w=np.array(
            [noise_power_w(psd, cfg.uav.bandwidth_hz, e.noise_figure_db) for _k, e in eves]
        ),
        hash=scenario_hash(cfg),
    )
    for value in vars(scen).values():
        if isinstance(value, np.ndarray):
            value.setflags(write=False)
        elif isinstance(value, tuple):
            for v in value:
                if isinstance(v, np.ndarray):
                    v.setflags(write=False)
    return scen
