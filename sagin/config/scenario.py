"""The physical scenario (Sec. II, Tables I-II, Sec. V-A): the area, the base stations, the
satellites, the eavesdroppers, the UAVs and their movable antennas, the channel, the link and
the mission, composed by :class:`ScenarioConfig`."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Literal

from sagin.config.validation import (
    ConfigError,
    _finite,
    _non_negative,
    _positive,
    _require,
    _within,
)
from sagin.registry import Registry


@dataclass(frozen=True)
class AreaConfig:
    """The low-altitude service area (Sec. V-A) and its place on Earth."""

    x_min_m: float = 0.0
    """West edge of the area in the local ENU frame [m]."""
    x_max_m: float = 500.0
    """East edge [m]."""
    y_min_m: float = 0.0
    """South edge [m]."""
    y_max_m: float = 500.0
    """North edge [m]."""
    latitude_deg: float = 32.06
    """Geodetic latitude (WGS84) of the ENU origin [deg]; paper silent (MODEL.md)."""
    longitude_deg: float = 118.79
    """Geodetic longitude of the ENU origin [deg]."""
    altitude_m: float = 0.0
    """Height of the ENU origin above the WGS84 ellipsoid [m]."""

    def _validate(self, key: str) -> None:
        for name in ("x_min_m", "x_max_m", "y_min_m", "y_max_m", "altitude_m"):
            _finite(f"{key}.{name}", getattr(self, name))
        _require(self.x_max_m > self.x_min_m, f"{key}.x_max_m", "must exceed x_min_m")
        _require(self.y_max_m > self.y_min_m, f"{key}.y_max_m", "must exceed y_min_m")
        _require(-90 <= self.latitude_deg <= 90, f"{key}.latitude_deg", "must be in [-90, 90]")
        _require(
            -180 <= self.longitude_deg <= 180, f"{key}.longitude_deg", "must be in [-180, 180]"
        )


@dataclass(frozen=True)
class TerrestrialBSConfig:
    """A fixed-altitude A2G base station (GBS or ABS) with a UPA (Table I)."""

    position_m: tuple[float, float, float] = (250.0, 250.0, 25.0)
    """Array reference point (x, y, z) in the ENU frame [m]."""
    carrier_hz: float = 6.7e9
    """Carrier frequency [Hz]."""
    tx_power_dbm: float = 46.0
    """Total transmit power, split among the served UAVs [dBm]."""
    array_shape: tuple[int, int] = (4, 4)
    """UPA elements (rows along the tilted vertical axis, columns along the horizontal axis)."""
    spacing_wavelengths: float = 0.5
    """Element spacing in carrier wavelengths."""
    boresight_azimuth_deg: float = 45.0
    """Azimuth of the array normal, counter-clockwise from east (ENU x axis) [deg]."""
    tilt_deg: float = -10.0
    """Elevation of the array normal: negative = downtilt, positive = uptilt [deg]."""
    capacity: int = 8
    """Connectivity capacity C_b^max: most UAVs served at once (eq. association_capacity)."""

    def _validate(self, key: str) -> None:
        for i, v in enumerate(self.position_m):
            _finite(f"{key}.position_m[{i}]", v)
        _require(self.position_m[2] >= 0, f"{key}.position_m[2]", "height must be >= 0 m")
        _positive(f"{key}.carrier_hz", self.carrier_hz)
        _within(f"{key}.tx_power_dbm", self.tx_power_dbm, -30.0, 100.0, "dBm")
        _require(all(n >= 1 for n in self.array_shape), f"{key}.array_shape", "must be >= 1")
        _positive(f"{key}.spacing_wavelengths", self.spacing_wavelengths)
        _require(-90 <= self.tilt_deg <= 90, f"{key}.tilt_deg", "must be in [-90, 90]")
        _finite(f"{key}.boresight_azimuth_deg", self.boresight_azimuth_deg)
        _require(self.capacity >= 1, f"{key}.capacity", f"must be >= 1, got {self.capacity}")


@dataclass(frozen=True)
class AerialBSConfig(TerrestrialBSConfig):
    """The aerial base station (ABS): a :class:`TerrestrialBSConfig` with the ABS's defaults
    (Table I: another carrier, uptilted), so an ABS given with a few keys keeps the rest."""

    position_m: tuple[float, float, float] = (100.0, 400.0, 25.0)
    carrier_hz: float = 4.7e9
    boresight_azimuth_deg: float = -45.0
    tilt_deg: float = 30.0


@dataclass(frozen=True)
class LeoConfig:
    """LEO satellites (Table I) and their ephemerides."""

    count: int = 2
    """Number of satellites S."""
    altitude_m: float = 550e3
    """Altitude of the generated circular orbits [m] (ignored when ``tle_file`` is given)."""
    inclination_deg: float = 53.0
    """Inclination of the generated orbits [deg]; paper silent (MODEL.md)."""
    pass_offsets_deg: tuple[float, ...] = (0.0, -5.2)
    """Angle at the Earth's centre, along each generated orbit, from the point overhead the
    service area to the satellite at the epoch [deg]: 0 = overhead, negative = still
    approaching (-5.2 deg is about 40 deg elevation at 550 km)."""
    carrier_hz: float = 2.185e9
    """Carrier frequency [Hz]."""
    tx_power_dbm: float = 64.0
    """Total transmit power [dBm] (Table I: 34 dBW)."""
    array_shape: tuple[int, int] = (8, 8)
    """Nadir-pointing UPA K_x x K_y."""
    spacing_wavelengths: float = 0.5
    """Element spacing in carrier wavelengths."""
    capacity: int = 8
    """Connectivity capacity of each satellite."""
    tle_file: str | None = None
    """Optional file with ``count`` two-line element sets (name lines allowed)."""
    min_elevation_deg: float = 10.0
    """Elevation below which a satellite counts as not visible: the environment masks its link
    (the link layer itself cuts service only below the horizon, 0 deg) [deg]."""

    def _validate(self, key: str) -> None:
        _require(self.count >= 1, f"{key}.count", f"must be >= 1, got {self.count}")
        _require(
            self.tle_file is None or Path(self.tle_file).is_file(),
            f"{key}.tle_file",
            f"no such file: {self.tle_file!r}",
        )
        _positive(f"{key}.altitude_m", self.altitude_m)
        _require(0 <= self.inclination_deg <= 180, f"{key}.inclination_deg", "must be in [0, 180]")
        _require(
            self.tle_file is not None or len(self.pass_offsets_deg) == self.count,
            f"{key}.pass_offsets_deg",
            f"needs one entry per satellite ({self.count}), got {len(self.pass_offsets_deg)}",
        )
        _positive(f"{key}.carrier_hz", self.carrier_hz)
        _within(f"{key}.tx_power_dbm", self.tx_power_dbm, -30.0, 100.0, "dBm")
        _require(all(n >= 1 for n in self.array_shape), f"{key}.array_shape", "must be >= 1")
        _positive(f"{key}.spacing_wavelengths", self.spacing_wavelengths)
        _require(self.capacity >= 1, f"{key}.capacity", f"must be >= 1, got {self.capacity}")
        _require(
            -90 <= self.min_elevation_deg < 90, f"{key}.min_elevation_deg", "must be in [-90, 90)"
        )


@dataclass(frozen=True)
class EveConfig:
    """The single-antenna passive eavesdropper on the GBS band (Sec. II-C)."""

    position_m: tuple[float, float, float] = (300.0, 300.0, 1.5)
    """Known Eve position q_e in the ENU frame [m]; paper silent (MODEL.md)."""
    noise_figure_db: float = 7.0
    """Eve's receiver noise figure [dB]."""

    def _validate(self, key: str) -> None:
        for i, v in enumerate(self.position_m):
            _finite(f"{key}.position_m[{i}]", v)
        _require(self.position_m[2] >= 0, f"{key}.position_m[2]", "height must be >= 0 m")
        _within(f"{key}.noise_figure_db", self.noise_figure_db, 0.0, 30.0, "dB")


@dataclass(frozen=True)
class PropulsionConfig:
    """Rotary-wing propulsion model of Zeng et al. (2019), Table II."""

    blade_profile_power_w: float = 79.86
    """P_0 [W]."""
    induced_power_w: float = 88.63
    """P_1 [W]."""
    tip_speed_mps: float = 120.0
    """U_tip [m/s]."""
    induced_velocity_mps: float = 4.03
    """v_0, mean rotor-induced velocity in hover [m/s]."""
    fuselage_drag_ratio: float = 0.6
    """d_0 (r_drag)."""
    air_density_kgpm3: float = 1.225
    """rho [kg/m^3]."""
    rotor_solidity: float = 0.05
    """s (S)."""
    rotor_disk_area_m2: float = 0.503
    """A [m^2]."""

    def _validate(self, key: str) -> None:
        for f in dataclasses.fields(self):
            _positive(f"{key}.{f.name}", getattr(self, f.name))


@dataclass(frozen=True)
class UAVConfig:
    """The swarm (Table II)."""

    count: int = 20
    """Number of UAVs U."""
    altitude_m: float = 100.0
    """Fixed flight altitude H [m]."""
    speed_mps: float = 20.0
    """Constant horizontal speed v [m/s]."""
    bandwidth_hz: float = 1e6
    """Bandwidth of each UAV's serving link [Hz]."""
    min_separation_m: float = 3.0
    """Collision distance d_min (eq. mobility_collision) [m]."""
    noise_figure_db: float = 7.0
    """UAV receiver noise figure [dB]; paper silent (MODEL.md)."""
    ula_elements: int = 64
    """Elements of the upper ULA for A2S links (paper: K, the satellite's element count)."""
    ula_spacing_wavelengths: float = 0.5
    """Upper-ULA spacing in LEO carrier wavelengths."""
    communication_range_m: float = 100.0
    """Range within which neighbours are observed (eq. uav_observation_feature) [m]."""
    edge_margin_m: float = 25.0
    """Distance of the start and goal lines from the area edges [m]."""
    propulsion: PropulsionConfig = field(default_factory=PropulsionConfig)
    """Propulsion power parameters."""

    def _validate(self, key: str) -> None:
        _require(self.count >= 1, f"{key}.count", f"must be >= 1, got {self.count}")
        _positive(f"{key}.altitude_m", self.altitude_m)
        _positive(f"{key}.speed_mps", self.speed_mps)
        _positive(f"{key}.bandwidth_hz", self.bandwidth_hz)
        _positive(f"{key}.min_separation_m", self.min_separation_m)
        _within(f"{key}.noise_figure_db", self.noise_figure_db, 0.0, 30.0, "dB")
        _require(self.ula_elements >= 1, f"{key}.ula_elements", "must be >= 1")
        _positive(f"{key}.ula_spacing_wavelengths", self.ula_spacing_wavelengths)
        _positive(f"{key}.communication_range_m", self.communication_range_m)
        _non_negative(f"{key}.edge_margin_m", self.edge_margin_m)
        self.propulsion._validate(f"{key}.propulsion")


@dataclass(frozen=True)
class MAConfig:
    """The movable-antenna array beneath each UAV (Sec. II-B1, eq. ma_shift_action)."""

    nominal_shape: tuple[int, int] = (2, 2)
    """Nominal layout (rows, cols) of the M = rows*cols antennas; the paper's 2x2 array."""
    nominal_spacing_wavelengths: float = 0.5
    """Spacing of the nominal layout, in reference wavelengths."""
    min_spacing_wavelengths: float = 0.5
    """Minimum inter-antenna spacing d~_min (eq. problem_c7), in reference wavelengths."""
    region_half_width_wavelengths: float = 4.0
    """Half-width D of the square movable region [-D, D]^2, in reference wavelengths."""
    num_shifts: int = 9
    """N_sh rigid-body shifts, a sqrt(N_sh) x sqrt(N_sh) grid (must be a perfect square)."""
    max_shift_wavelengths: float = 3.75
    """Largest shift along x or y, in reference wavelengths; 3.75 = D - half the nominal
    aperture, so the outer shifts touch the region edge."""
    grid_points_per_axis: int = 7
    """Per-antenna candidate grid (HR ablation): n x n points over the region (paper: 49)."""
    reference: Literal["longest_a2g", "gbs", "abs"] = "longest_a2g"
    """Which carrier's wavelength sizes the region and spacings (paper ambiguous, MODEL.md)."""

    @property
    def num_antennas(self) -> int:
        """M, the number of movable antennas."""
        return self.nominal_shape[0] * self.nominal_shape[1]

    def _validate(self, key: str) -> None:
        _require(all(n >= 1 for n in self.nominal_shape), f"{key}.nominal_shape", "must be >= 1")
        _positive(f"{key}.nominal_spacing_wavelengths", self.nominal_spacing_wavelengths)
        _positive(f"{key}.min_spacing_wavelengths", self.min_spacing_wavelengths)
        _positive(f"{key}.region_half_width_wavelengths", self.region_half_width_wavelengths)
        _require(
            self.nominal_spacing_wavelengths >= self.min_spacing_wavelengths,
            f"{key}.nominal_spacing_wavelengths",
            f"{self.nominal_spacing_wavelengths} is below the minimum MA spacing "
            f"{self.min_spacing_wavelengths}",
        )
        d = self.region_half_width_wavelengths
        rows, cols = self.nominal_shape
        half_aperture = 0.5 * (max(rows, cols) - 1) * self.nominal_spacing_wavelengths
        _require(
            half_aperture <= d,
            f"{key}.region_half_width_wavelengths",
            f"region [-{d}, {d}]^2 is too small for {self.num_antennas} antennas at spacing "
            f"{self.nominal_spacing_wavelengths} (needs half-width >= {half_aperture})",
        )
        root = math.isqrt(self.num_shifts) if self.num_shifts >= 1 else 0
        _require(
            self.num_shifts >= 1 and root * root == self.num_shifts,
            f"{key}.num_shifts",
            f"must be a perfect square (a k x k shift grid), got {self.num_shifts}",
        )
        _non_negative(f"{key}.max_shift_wavelengths", self.max_shift_wavelengths)
        # The shift grid is k x k over [-S, S]^2; its innermost shift has |component|
        # 0 (odd k) or S/(k-1) (even k). At least that one must keep the array inside.
        inner = 0.0 if root % 2 == 1 else self.max_shift_wavelengths / (root - 1)
        _require(
            inner + half_aperture <= d + 1e-9,
            f"{key}.max_shift_wavelengths",
            "no rigid-body shift keeps the array inside the region (eq. mask_ma would be empty)",
        )
        n = self.grid_points_per_axis
        _require(n >= 2, f"{key}.grid_points_per_axis", f"must be >= 2, got {n}")
        pitch = 2 * d / (n - 1)
        # Points of the candidate grid that are pairwise >= min spacing apart: a sub-lattice
        # with stride ceil(min_spacing / pitch) along each axis.
        stride = max(1, math.ceil(self.min_spacing_wavelengths / pitch - 1e-12))
        usable = (1 + (n - 1) // stride) ** 2
        _require(
            usable >= self.num_antennas,
            f"{key}.grid_points_per_axis",
            f"a {n}x{n} grid over the region holds only {usable} points at the minimum "
            f"spacing, fewer than M = {self.num_antennas}",
        )


CHANNEL_MODELS: Registry[object] = Registry("channel model", builtin=("paper",))
"""The channel models ``scenario.channel.model`` may name, and their objects: the one table of
them. A configuration naming an unknown model is refused when it is loaded; the objects (each a
:class:`sagin.phy.channel_models.ChannelModel`, a type this lowest layer cannot name) are
registered by :mod:`sagin.phy.channel_models` (the paper's, built in) and by plugins
(:func:`sagin.phy.channel_models.register_channel_model`)."""


@dataclass(frozen=True)
class ChannelConfig:
    """A2G channel parameters (Sec. II-B, V-A) and the fast-fading statistics."""

    los_a: float = 9.61
    """Urban LoS-probability constant a."""
    los_b: float = 0.16
    """Urban LoS-probability constant b."""
    eta_los_db: float = 1.0
    """Additional LoS loss eta_LoS [dB] (A2G and A2S)."""
    eta_nlos_db: float = 20.0
    """Additional NLoS loss eta_NLoS [dB]."""
    num_paths: int = 3
    """L geometric paths: one direct path and L-1 single-bounce paths via static scatterers."""
    scatterer_height_m: tuple[float, float] = (5.0, 30.0)
    """Height range of the static scatterers (building facades) [m]."""
    rician_k_db: float = 10.0
    """K-factor of the per-path fast fading around the static path gain [dB]; paper silent."""
    num_realizations: int = 100
    """N_ff fast-fading realizations per slot for ergodic averages (Fig. 5b: 100)."""
    noise_psd_dbm_hz: float = -174.0
    """Thermal noise power spectral density [dBm/Hz]."""
    model: str = "paper"
    """The A2G propagation model (:data:`CHANNEL_MODELS`): ``paper`` is Sec. II-B's; a plugin
    registers others (``examples/rayleigh_channel.py``)."""

    def _validate(self, key: str) -> None:
        _require(self.model in CHANNEL_MODELS, f"{key}.model", CHANNEL_MODELS.unknown(self.model))
        _positive(f"{key}.los_a", self.los_a)
        _positive(f"{key}.los_b", self.los_b)
        _within(f"{key}.eta_los_db", self.eta_los_db, 0.0, 60.0, "dB")
        _within(f"{key}.eta_nlos_db", self.eta_nlos_db, 0.0, 60.0, "dB")
        _require(self.num_paths >= 1, f"{key}.num_paths", f"must be >= 1, got {self.num_paths}")
        lo, hi = self.scatterer_height_m
        for i, h in enumerate(self.scatterer_height_m):
            _within(f"{key}.scatterer_height_m[{i}]", h, 0.0, 1000.0, "m")
        _require(0 <= lo <= hi, f"{key}.scatterer_height_m", "must satisfy 0 <= low <= high")
        _within(f"{key}.rician_k_db", self.rician_k_db, -30.0, 40.0, "dB")
        _require(self.num_realizations >= 1, f"{key}.num_realizations", "must be >= 1")
        _within(f"{key}.noise_psd_dbm_hz", self.noise_psd_dbm_hz, -220.0, -100.0, "dBm/Hz")


@dataclass(frozen=True)
class WorldChangeConfig:
    """How the static world changed after the channel knowledge map was built (not in the
    paper; its future work: time-varying maps, dynamic scatterers). The map keeps the world it
    was measured in; the true channel sees the changed one (MODEL.md, "A map that ages")."""

    moved_fraction: float = 0.0
    """Share of the A2G scatterers (all stations together) that moved, in [0, 1]: the nearest
    whole number of them, chosen at random. 0: the world is the map's."""
    displacement_m: float = 0.0
    """How far each moved scatterer went, horizontally in a random direction [m]; 0 redraws it
    over the area and the height range as the world was first drawn (one scatterer gone,
    another elsewhere: the path count stays L)."""
    remap: bool = False
    """The map is measured again after the change (the offline refresh): the reference an
    online refresh is measured against."""
    seed: int = 0
    """Seed of the change: which scatterers move, and where, and where new blockers stand."""
    new_blockers: int = 0
    """Buildings put up since the map was measured (not in the paper): vertical cylinders of
    ``blocker_radius_m`` and ``blocker_height_m``, centred uniformly over the area, clear of
    every A2G BS and the fixed Eves. A BS's direct path to a receiver whose line of sight
    passes through one loses ``blockage_loss_db`` (:mod:`sagin.phy.blockage`). 0: none."""
    blocker_radius_m: float = 25.0
    """Radius of a new blocker [m]."""
    blocker_height_m: float = 60.0
    """Height of a new blocker [m]; below the UAV altitude (the UAVs fly over them)."""
    blockage_loss_db: float = 20.0
    """What a blocker takes from the direct path's power [dB] (the scattered paths keep theirs:
    single-bounce paths via scatterers are not traced through blockers)."""

    def _validate(self, key: str) -> None:
        _require(
            self.new_blockers >= 0,
            f"{key}.new_blockers",
            f"must be >= 0 (a count of buildings), got {self.new_blockers}",
        )
        _positive(f"{key}.blocker_radius_m", self.blocker_radius_m)
        _positive(f"{key}.blocker_height_m", self.blocker_height_m)
        _within(f"{key}.blockage_loss_db", self.blockage_loss_db, 0.0, 200.0, "dB")
        _finite(f"{key}.moved_fraction", self.moved_fraction)
        _require(
            0.0 <= self.moved_fraction <= 1.0,
            f"{key}.moved_fraction",
            f"must be in [0, 1] (a share of the scatterers), got {self.moved_fraction!r}",
        )
        _finite(f"{key}.displacement_m", self.displacement_m)
        _non_negative(f"{key}.displacement_m", self.displacement_m)
        _require(self.seed >= 0, f"{key}.seed", f"must be >= 0 (a NumPy seed), got {self.seed}")


@dataclass(frozen=True)
class LinkConfig:
    """Transceiver processing (Sec. V-B: MMSE transmit beamforming and receive combining)."""

    combining: Literal["mmse", "svd"] = "mmse"
    """Receive combiner: MMSE given the precoders, or the dominant left singular vector."""
    rzf_regularization: Literal["mmse", "zf"] = "mmse"
    """RZF regularization: ``mmse`` (n sigma^2 / P, the MMSE precoder) or ``zf`` (none; where
    the served UAVs' effective channels are linearly dependent, e.g. several on one satellite,
    the pseudo-inverse, :func:`sagin.phy.link.rzf_precoders`)."""
    leo_interference: bool = False
    """Add, at each LEO-served UAV, the downlinks of the other satellites on the same carrier
    as interference (full frequency reuse, Sec. V-A); off: the paper's eq. received_sinr, which
    sums interference over the serving BS's own users only (MODEL.md)."""

    def _validate(self, key: str) -> None:  # Literal types are checked by from_dict
        del key


RANDOM_LAYOUT_GAP = 5.0
"""Smallest spacing of random starts (and goals) along their edge, in units of d_min."""


@dataclass(frozen=True)
class MissionConfig:
    """Time slots and the UAVs' start/goal layout (Sec. II-C, Table III)."""

    num_slots: int = 40
    """N slots per mission (episode)."""
    slot_s: float = 1.0
    """delta_D, slot length [s]; paper silent (MODEL.md)."""
    num_headings: int = 8
    """K_dir discrete headings, uniformly spaced; paper silent (MODEL.md)."""
    epoch_utc: str = "2026-03-20T04:00:00"
    """Mission start (UTC, ISO 8601), the epoch of the generated satellite orbits."""
    layout: Literal["fixed", "random"] = "fixed"
    """Start/goal layout: ``fixed`` (the same west-to-east lines every mission; paper silent,
    MODEL.md) or ``random``: drawn per mission from its seed (a crossing direction of the four
    and random spaced positions on the two opposite edges), so that held-out missions are
    unseen situations and not only unseen fading."""
    eve: Literal["fixed", "random"] = "fixed"
    """Eavesdropper position: ``fixed`` (``eve.position_m``) or ``random``: drawn per mission
    from its seed, uniform over the area at the height of ``eve.position_m`` (paper
    silent: one known Eve)."""
    collision_check: Literal["instant", "segment"] = "instant"
    """Where ``d_min`` holds (eq. mobility_collision): ``instant``, at the slot instants (the
    paper's check), or ``segment``, at every time, on the straight segments flown between
    them (the masks and the resolver keep every UAV able to fall back to its goal path,
    :func:`sagin.env.resolver.resolve_segment_collisions`; MODEL.md)."""
    late_joiners: int = 0
    """UAVs that take off after the mission has started (not in the paper: the whole swarm
    flies every slot). Which UAVs, and each one's take-off slot, are drawn per mission from
    its seed: the slot uniform over ``1 .. n_u``, ``n_u`` the last slot from which UAV ``u``
    still reaches its goal in time; until then it waits on the ground at its start, takes no
    BS slot, spends no energy and does not act (MODEL.md, "A changing swarm")."""
    early_leavers: int = 0
    """UAVs that land before the mission ends, where they are (a battery or a task that ends
    early; not in the paper). Which UAVs, and each one's landing slot (uniform over
    ``1 .. N - 1``), are drawn per mission from its seed; after landing a UAV takes no BS
    slot, spends no energy, does not act and owes no arrival. Disjoint from the late
    joiners."""

    @property
    def duration_s(self) -> float:
        """T_s = N delta_D [s]."""
        return self.num_slots * self.slot_s

    def _validate(self, key: str) -> None:
        _require(self.num_slots >= 1, f"{key}.num_slots", "must be >= 1")
        _positive(f"{key}.slot_s", self.slot_s)
        _require(self.num_headings >= 3, f"{key}.num_headings", "must be >= 3")
        try:
            parse_epoch_utc(self.epoch_utc)
        except ValueError as exc:
            raise ConfigError(f"{key}.epoch_utc: {exc}") from None
        _require(self.late_joiners >= 0, f"{key}.late_joiners", "must be >= 0")
        _require(self.early_leavers >= 0, f"{key}.early_leavers", "must be >= 0")
        churn = self.late_joiners + self.early_leavers
        _require(
            churn == 0 or self.collision_check == "instant",
            f"{key}.late_joiners",
            "a changing swarm (late_joiners, early_leavers) needs collision_check: instant "
            "(the segment check plans every UAV's path to its goal)",
        )
        _require(
            churn == 0 or self.num_slots >= 2,
            f"{key}.early_leavers",
            "a changing swarm needs num_slots >= 2 (a UAV joins or lands at a slot inside "
            "the mission)",
        )

    @property
    def changing_swarm(self) -> bool:
        """Whether some UAVs join late or land early (:attr:`late_joiners`,
        :attr:`early_leavers`)."""
        return self.late_joiners + self.early_leavers > 0


def parse_epoch_utc(text: str) -> datetime:
    """Parse an ISO 8601 UTC time (naive times are taken as UTC)."""

    dt = datetime.fromisoformat(text.replace("Z", "+00:00"))
    return dt.replace(tzinfo=UTC) if dt.tzinfo is None else dt.astimezone(UTC)


@dataclass(frozen=True)
class ScenarioConfig:
    """The whole physical scenario of Sec. II and V-A."""

    area: AreaConfig = field(default_factory=AreaConfig)
    gbs: TerrestrialBSConfig = field(default_factory=TerrestrialBSConfig)
    """The ground base station (GBS), BS index 0."""
    abs: AerialBSConfig = field(default_factory=AerialBSConfig)
    """The aerial base station (ABS), the first index after the GBSs."""
    leo: LeoConfig = field(default_factory=LeoConfig)
    eve: EveConfig = field(default_factory=EveConfig)
    """The eavesdropper (Eve 0)."""
    extra_gbs: tuple[TerrestrialBSConfig, ...] = ()
    """More ground base stations (not in the paper: one GBS). Indexed after ``gbs``; every Eve
    listens to every GBS's downlink, each BS on its own carrier without inter-BS interference
    (MODEL.md, "Scenarios beyond the paper's")."""
    extra_abs: tuple[AerialBSConfig, ...] = ()
    """More aerial base stations (not in the paper: one ABS), indexed after ``abs``."""
    extra_eves: tuple[EveConfig, ...] = ()
    """More eavesdroppers (not in the paper: one Eve). The secrecy rate on a GBS link is
    against the strongest of them (non-colluding Eves, MODEL.md)."""
    uav: UAVConfig = field(default_factory=UAVConfig)
    ma: MAConfig = field(default_factory=MAConfig)
    channel: ChannelConfig = field(default_factory=ChannelConfig)
    world_change: WorldChangeConfig = field(default_factory=WorldChangeConfig)
    link: LinkConfig = field(default_factory=LinkConfig)
    mission: MissionConfig = field(default_factory=MissionConfig)
    seed: int = 0
    """Seed of the static world: scatterer positions (fast fading is seeded per episode)."""

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            sub = getattr(self, f.name)
            if dataclasses.is_dataclass(sub):
                sub._validate(f"scenario.{f.name}")  # type: ignore[union-attr]
            elif isinstance(sub, tuple):  # extra_gbs, extra_abs, extra_eves
                for i, item in enumerate(sub):
                    item._validate(f"scenario.{f.name}[{i}]")
        _require(self.seed >= 0, "scenario.seed", f"must be >= 0 (a NumPy seed), got {self.seed}")
        self._validate_cross()

    def _validate_cross(self) -> None:
        a, u, m = self.area, self.uav, self.mission
        for name, bs in self.a2g_stations():
            _x, _y, z = bs.position_m
            _require(
                z < u.altitude_m,
                f"scenario.{name}.position_m[2]",
                f"BS height {z} m must be below the UAV altitude {u.altitude_m} m (A2G link)",
            )
        # Start line: the UAVs start on the west edge and finish on the east edge (MODEL.md).
        line = (a.y_max_m - a.y_min_m) - 2 * u.edge_margin_m
        _require(
            line >= 0 and a.x_max_m - a.x_min_m > 2 * u.edge_margin_m,
            "scenario.uav.edge_margin_m",
            f"{u.edge_margin_m} m leaves no room inside the area",
        )
        max_uavs = 1 if line <= 0 else math.floor(line / u.min_separation_m + 1e-9) + 1
        _require(
            u.count <= max_uavs,
            "scenario.uav.count",
            f"{u.count} UAVs do not fit: the {line:g} m start line holds at most {max_uavs} "
            f"UAVs at d_min = {u.min_separation_m} m",
        )
        # Every UAV must be able to reach its goal at the constant speed within N slots.
        # Each UAV flies west to east at its own y (MODEL.md), a distance of ``width``.
        longest = (a.x_max_m - a.x_min_m) - 2 * u.edge_margin_m
        reach = u.speed_mps * m.duration_s
        _require(
            longest <= reach,
            "scenario.mission.num_slots",
            f"the longest start-goal distance {longest:.1f} m exceeds v*N*delta_D = {reach:.1f} m",
        )
        if m.layout == "random":  # sagin.phy.scenario.random_start_goal_layout
            diagonal = math.hypot(a.x_max_m - a.x_min_m - 2 * u.edge_margin_m, line)
            _require(
                diagonal <= reach,
                "scenario.mission.layout",
                f"random layouts need start-goal distances up to {diagonal:.0f} m, more than "
                f"a mission flies ({reach:.0f} m)",
            )
            edge = min(line, a.x_max_m - a.x_min_m - 2 * u.edge_margin_m)
            gap = RANDOM_LAYOUT_GAP * u.min_separation_m
            _require(
                (u.count - 1) * gap <= edge,
                "scenario.uav.count",
                f"{u.count} UAVs do not fit an edge of the area {gap:g} m apart "
                "(mission.layout: random)",
            )
        _require(
            m.late_joiners + m.early_leavers < u.count,
            "scenario.mission.late_joiners",
            f"late_joiners + early_leavers = {m.late_joiners + m.early_leavers} leaves none of "
            f"the {u.count} UAVs (scenario.uav.count) flying the whole mission; a UAV either "
            "joins late or lands early, and at least one flies every slot",
        )
        wc = self.world_change
        if wc.new_blockers:
            _require(
                wc.blocker_height_m < u.altitude_m,
                "scenario.world_change.blocker_height_m",
                f"{wc.blocker_height_m} m must be below the UAV altitude {u.altitude_m} m "
                "(scenario.uav.altitude_m): the UAVs fly over the blockers",
            )
            _require(
                self.channel.model == "paper",
                "scenario.world_change.new_blockers",
                f"blocks the paper's direct path; scenario.channel.model {self.channel.model!r} "
                "has its own paths",
            )
        for name, eve in self.eavesdroppers():
            ex, ey, _ = eve.position_m
            _require(
                a.x_min_m <= ex <= a.x_max_m and a.y_min_m <= ey <= a.y_max_m,
                f"scenario.{name}.position_m",
                "Eve must lie inside the service area",
            )

    def a2g_stations(self) -> list[tuple[str, TerrestrialBSConfig]]:
        """The A2G base stations in BS-index order, each with its key: the GBSs (``gbs``,
        ``extra_gbs[i]``), then the ABSs (``abs``, ``extra_abs[i]``)."""
        gbs = [("gbs", self.gbs)] + [(f"extra_gbs[{i}]", b) for i, b in enumerate(self.extra_gbs)]
        abs_ = [("abs", self.abs)] + [(f"extra_abs[{i}]", b) for i, b in enumerate(self.extra_abs)]
        return gbs + abs_

    def eavesdroppers(self) -> list[tuple[str, EveConfig]]:
        """The Eves in order, each with its key (``eve``, ``extra_eves[i]``)."""
        extra = [(f"extra_eves[{i}]", e) for i, e in enumerate(self.extra_eves)]
        return [("eve", self.eve), *extra]
