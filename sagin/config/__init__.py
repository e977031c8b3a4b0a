"""Typed, frozen configuration of the scenario (Tables I-II, Sec. V-A) and of training (Table III).

Every field has a unit in its name and a docstring. Configurations are built from nested
dictionaries (YAML files) by :func:`from_dict`, which refuses unknown keys, wrong types and
physically invalid values with a :class:`ConfigError` naming the dotted key. Nothing is clamped.

The embedded profiles live in ``sagin/configs/``: ``paper.yaml`` (the paper's values) and
``quick.yaml`` (a small instance for tests and laptops). Values the paper leaves open are
listed, with reasons, in ``docs/MODEL.md``.

Example::

    cfg = load_config("paper", overrides=["scenario.uav.count=10"])
    cfg.scenario.uav.count  # 10
"""

from __future__ import annotations

import dataclasses
import math
import os
import re
import types
import typing
from dataclasses import dataclass, field
from datetime import UTC, datetime
from importlib import resources
from pathlib import Path
from typing import Any, ClassVar, Literal, TypeVar, Union, get_args, get_origin

import yaml

from sagin.registry import Registry

__all__ = [
    "CHANNEL_MODELS",
    "REWARDS",
    "AOConfig",
    "AerialBSConfig",
    "AreaConfig",
    "CKMConfig",
    "ChannelConfig",
    "Config",
    "ConfigError",
    "EveConfig",
    "LeoConfig",
    "LinkConfig",
    "MAConfig",
    "MADDPGConfig",
    "MissionConfig",
    "PropulsionConfig",
    "ScenarioConfig",
    "TerrestrialBSConfig",
    "TrainConfig",
    "UAVConfig",
    "apply_overrides",
    "differing_keys",
    "from_dict",
    "load_config",
    "load_config_file",
    "to_dict",
]


class ConfigError(ValueError):
    """An invalid configuration; the message names the dotted key and the reason."""


def _require(cond: bool, key: str, reason: str) -> None:
    if not cond:
        raise ConfigError(f"{key}: {reason}")


def _finite(key: str, value: float) -> None:
    _require(math.isfinite(value), key, f"must be finite, got {value!r}")


def _within(key: str, value: float, lo: float, hi: float, unit: str) -> None:
    """A physical value in the range where the model's arithmetic holds (no overflow to inf or
    NaN rewards downstream): finite and in ``[lo, hi]``."""
    _finite(key, value)
    _require(lo <= value <= hi, key, f"must be in [{lo:g}, {hi:g}] {unit}, got {value!r}")


def _positive(key: str, value: float) -> None:
    _finite(key, value)
    _require(value > 0, key, f"must be > 0, got {value!r}")


def _non_negative(key: str, value: float) -> None:
    _finite(key, value)
    _require(value >= 0, key, f"must be >= 0, got {value!r}")


# --------------------------------------------------------------------------------------
# Scenario
# --------------------------------------------------------------------------------------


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


# --------------------------------------------------------------------------------------
# Training (Table III)
# --------------------------------------------------------------------------------------


REWARDS: Registry[object] = Registry("reward", builtin=("hybrid", "difference"))
"""The reward functions ``train.credit`` may name, and their objects: the one table of them. A
configuration naming an unknown reward is refused when it is loaded; the functions (each a
:data:`sagin.env.reward.RewardFn`, a type this lowest layer cannot name) are registered by
:mod:`sagin.env.reward` (the built-in ones) and by plugins
(:func:`sagin.env.reward.register_reward`)."""


@dataclass(frozen=True)
class TrainConfig:
    """MAPPO-RBHR hyperparameters (Table III).

    Six of its fields are the environment's reward and observation options (``reward_beta``,
    ``credit``, ``lookahead``, ``eve_feature``, ``rank_feature``, ``reward_position``): this is
    their one definition, which :class:`sagin.env.options.EnvOptions` takes by name.
    """

    actor_hidden: tuple[int, ...] = (128, 128)
    """Actor hidden layer widths."""
    critic_hidden: tuple[int, ...] = (256, 256, 256)
    """Centralized critic hidden layer widths."""
    activation: Literal["tanh", "relu"] = "tanh"
    """Hidden activation."""
    learning_rate: float = 1e-4
    """Adam learning rate (actor and critic)."""
    learning_rate_final: float | None = None
    """Learning rate at the end of training, annealed linearly from ``learning_rate`` over the
    run (SB3's ``LinearSchedule``); None keeps it constant (Table III)."""
    gamma: float = 0.99
    """Discount factor."""
    gae_lambda: float = 0.95
    """GAE parameter lambda."""
    clip_range: float = 0.2
    """PPO clipping epsilon."""
    clip_range_vf: float = 0.2
    """Value clipping xi (eq. vf)."""
    n_epochs: int = 10
    """E_ppo epochs per update."""
    batch_size: int = 256
    """Mini-batch size."""
    ent_coef: float = 0.01
    """Entropy weight c_2."""
    ent_coef_final: float | None = None
    """Entropy weight at the end of training, annealed linearly from ``ent_coef`` over the run
    (``MAPPO(ent_coef_final=...)``); None keeps it constant (Table III). Not in the paper;
    MODEL.md."""
    vf_coef: float = 0.5
    """Value-loss weight c_1."""
    target_kl: float = 0.015
    """KL early-stop threshold kappa."""
    reward_beta: float = 0.5
    """Hybrid-reward weight beta (individual vs team); 1.0 is the individual-only reward (RB
    ablation). An environment option (:class:`sagin.env.options.EnvOptions`)."""
    value_normalization: bool = True
    """Critic predicts normalized values (running mean/std of the returns, as the reference
    MAPPO implementation's ValueNorm); paper silent (MODEL.md)."""
    episodes: int = 10000
    """Training episodes E."""
    episodes_per_update: int = 1
    """Episodes collected per PPO update (Algorithm 1: one)."""
    credit: str = "hybrid"
    """The reward function, by its name in :data:`REWARDS` (a plugin registers others with
    :func:`sagin.env.reward.register_reward`):
    ``hybrid`` mixes each UAV's own SEE (the paper's ``r_ind``) with the swarm's mean;
    ``difference`` first subtracts the SEE its power share costs the UAVs served with it
    (:func:`sagin.env.reward.power_share_externality`), so that the individual term credits a
    UAV with its contribution to the swarm's SEE (not in the paper; MODEL.md: measured, not
    the default). An environment option."""
    lookahead: bool = False
    """Observation option: the CSI source's candidate gains of every (link, shift) at the
    position each heading leads to in the local observation
    (:meth:`sagin.env.swarm.SwarmEnv.lookahead_gains`, ``K_dir B N_sh`` values). The reward is
    scored at the next position, which the default observation (gains at the current position,
    the paper's) does not show (MODEL.md). An environment option."""
    myopic_heads: bool = False
    """Per-head credit (``MAPPO(myopic_heads=True)``): the link and MA heads learn from the
    one-step TD residual, the heading head from GAE(lambda); not in the paper, MODEL.md."""
    team_heads: bool = False
    """Per-head credit (``MAPPO(team_heads=True)``): the link and MA heads learn from the
    swarm's mean advantage (the team reward's GAE, exactly: the hybrid rewards average to the
    team reward), the heading head from the UAV's own hybrid advantage; not in the paper,
    MODEL.md."""
    eve_feature: bool = False
    """Observation option: each UAV's single-user secrecy margin on the GBS link,
    :meth:`sagin.env.swarm.SwarmEnv.eve_margins` (one value at the current position, plus one
    per heading's next position with ``lookahead``); from the CSI source's paths and the known
    Eve channel, no acquisition (not in the paper, MODEL.md). An environment option."""
    rank_feature: bool = False
    """Observation option: for every BS, where the UAV's best candidate gain on it ranks among
    the swarm's (:meth:`sagin.env.swarm.SwarmEnv.gain_ranks`, 0 the weakest, 1 the strongest;
    ``B`` values). From the map features every UAV already has, so no acquisition; what a UAV
    needs to know whether it is the one that should yield a shared BS (not in the paper,
    MODEL.md). An environment option."""
    actor_input: Literal["local", "global"] = "local"
    """What the actor reads: its local observation (decentralized execution, the paper) or
    the local observation and the critic's global state (``global``: a diagnostic of how much
    of a gap is missing information, not a deployable policy; MODEL.md)."""
    link_head: Literal["linear", "per_bs"] = "linear"
    """The actor's link head: a linear layer of the actor's latent, one logit per BS (the
    paper's, SB3's), or one small network shared by all BSs scoring each BS from its own
    observation columns (``per_bs``, :class:`policies.actor_critic.PerBSLinkHead`; not in the
    paper, MODEL.md)."""
    reward_position: Literal["next", "current"] = "next"
    """Where the training reward scores a slot's link and MA: the position the UAV flies to
    (``next``, the objective every method is measured on) or the position the observation
    describes (``current``, the paper's r_{u,n} at q_u[n]); MODEL.md. Only the reward changes:
    ``info`` metrics stay at the next position, so both train for the same measured objective.
    An environment option."""
    bc_missions: int = 50
    """Warm-started arms (``mappo-rbhr-ckm-bc``): teacher missions behaviour-cloned before PPO,
    the first of the seed's training missions (not in the paper; MODEL.md)."""
    bc_epochs: int = 50
    """Warm-started arms: passes of behaviour cloning over the teacher's missions."""
    bc_learning_rate: float = 1e-3
    """Warm-started arms: Adam learning rate of behaviour cloning."""
    average_from: float | None = None
    """Weight averaging (``policies.callbacks.WeightAveragingCallback``): the fraction of the
    training missions after which the policy's parameters are averaged with equal weights,
    every ``average_every`` missions; ``final_model.zip`` is then the average and
    ``last_iterate_model.zip`` the last update's policy. None: the final model is the last
    iterate (the paper). Not in the paper; MODEL.md."""
    average_every: int = 30
    """Weight averaging: missions between two samples of the average."""
    num_seeds: int = 10
    """Independent seeds for the experiments."""

    def __post_init__(self) -> None:
        _require(all(w >= 1 for w in self.actor_hidden), "train.actor_hidden", "widths >= 1")
        if self.average_from is not None:
            _require(
                0 <= self.average_from < 1,
                "train.average_from",
                f"must be in [0, 1) (a fraction of the training missions), got {self.average_from}",
            )
        _require(self.average_every >= 1, "train.average_every", "must be >= 1 (missions)")
        _require(all(w >= 1 for w in self.critic_hidden), "train.critic_hidden", "widths >= 1")
        _positive("train.learning_rate", self.learning_rate)
        if self.learning_rate_final is not None:
            _non_negative("train.learning_rate_final", self.learning_rate_final)
        for name in ("gamma", "gae_lambda", "reward_beta"):
            v = getattr(self, name)
            _require(0 <= v <= 1, f"train.{name}", f"must be in [0, 1], got {v}")
        _positive("train.clip_range", self.clip_range)
        _positive("train.clip_range_vf", self.clip_range_vf)
        _require(self.n_epochs >= 1, "train.n_epochs", "must be >= 1")
        _require(self.batch_size >= 2, "train.batch_size", "must be >= 2")
        _non_negative("train.ent_coef", self.ent_coef)
        if self.ent_coef_final is not None:
            _non_negative("train.ent_coef_final", self.ent_coef_final)
        _non_negative("train.vf_coef", self.vf_coef)
        _positive("train.target_kl", self.target_kl)
        _require(self.episodes >= 1, "train.episodes", "must be >= 1")
        _require(
            not (self.myopic_heads and self.team_heads),
            "train.team_heads",
            "cannot be combined with train.myopic_heads (one credit per head)",
        )
        _require(self.episodes_per_update >= 1, "train.episodes_per_update", "must be >= 1")
        _require(self.num_seeds >= 1, "train.num_seeds", "must be >= 1")
        _require(self.bc_missions >= 1, "train.bc_missions", "must be >= 1")
        _require(self.bc_epochs >= 1, "train.bc_epochs", "must be >= 1")
        _positive("train.bc_learning_rate", self.bc_learning_rate)
        _require(self.credit in REWARDS, "train.credit", REWARDS.unknown(self.credit))


@dataclass(frozen=True)
class CKMConfig:
    """The channel knowledge map (Sec. III-A): measurement campaign, Kriging, stored grid."""

    layout: Literal["grid", "random"] = "grid"
    """Measurement locations: a regular grid over the area or uniform random points."""
    spacing_m: float = 12.5
    """Measurement grid spacing (``layout: grid``) [m]; 12.5 m gives 41 x 41 = 1681 points."""
    num_random_points: int = 1681
    """Number of measurement points for ``layout: random``."""
    gain_noise_db: float = 0.5
    """Std of the measurement noise on each path's power [dB]."""
    fraction_noise: float = 0.01
    """Std of the measurement noise on each path's power fraction."""
    length_noise_m: float = 1e-3
    """Std of the measurement noise on each path's excess length [m]."""
    direction_noise: float = 1e-3
    """Std of the noise on each component of the measured path directions."""
    variogram_model: Literal["gaussian", "spherical", "exponential", "linear", "power"] = "gaussian"
    """pykrige variogram model fitted to each feature; a failed fit falls back to spherical."""
    n_closest_points: int = 49
    """Neighbours used by each local ordinary-Kriging prediction."""
    map_spacing_m: float = 5.0
    """Spacing of the stored dense map; queries interpolate it (cubic spline) [m]."""
    cache_dir: str = "logs/ckm"
    """Folder of cached maps, keyed by the scenario and CKM hashes."""
    seed: int = 0
    """Seed of the measurement noise and random layouts."""

    def __post_init__(self) -> None:
        _positive("ckm.spacing_m", self.spacing_m)
        _require(self.num_random_points >= 4, "ckm.num_random_points", "must be >= 4")
        _non_negative("ckm.gain_noise_db", self.gain_noise_db)
        _non_negative("ckm.fraction_noise", self.fraction_noise)
        _non_negative("ckm.length_noise_m", self.length_noise_m)
        _non_negative("ckm.direction_noise", self.direction_noise)
        _require(self.n_closest_points >= 3, "ckm.n_closest_points", "must be >= 3")
        _positive("ckm.map_spacing_m", self.map_spacing_m)
        _require(bool(self.cache_dir), "ckm.cache_dir", "must not be empty")
        _require(self.seed >= 0, "ckm.seed", f"must be >= 0 (a NumPy seed), got {self.seed}")


@dataclass(frozen=True)
class AOConfig:
    """The AO baselines (Sec. V-B): per-slot alternating optimization with perfect CSI.

    The paper gives neither ``I_ao`` nor ``R``; the defaults are what fits 2 cores (MODEL.md).
    """

    iterations: int = 3
    """I_ao outer iterations per slot (heading, link and MA blocks in turn)."""
    restarts: int = 2
    """R restarts per slot: the first from the previous slot's decision, the rest random."""
    tolerance: float = 1e-6
    """Relative objective gain below which the outer iterations stop early."""
    seed: int = 0
    """Seed of the random restarts and of AO's own fast-fading draws."""
    objective: Literal["slot", "mission"] = "slot"
    """What each slot's optimization maximizes: ``slot``, the slot's own swarm SEE (bits over
    energy of the slot, the paper's per-slot AO); ``mission``, the mission's SEE so far with
    this slot added, ``(bits so far + slot bits) / (energy so far + slot energy)``: problem
    P1's ratio rather than a ratio of one slot (the same at slot 0)."""

    def __post_init__(self) -> None:
        _require(self.iterations >= 1, "ao.iterations", "must be >= 1")
        _require(self.restarts >= 1, "ao.restarts", "must be >= 1")
        _non_negative("ao.tolerance", self.tolerance)
        _require(self.seed >= 0, "ao.seed", f"must be >= 0 (a NumPy seed), got {self.seed}")


@dataclass(frozen=True)
class MADDPGConfig:
    """MADDPG-CSI (Sec. V-B, Lowe et al. 2017); the paper gives no hyperparameters (MODEL.md)."""

    actor_hidden: tuple[int, ...] = (128, 128)
    """Shared actor hidden layer widths (as the PPO actors)."""
    critic_hidden: tuple[int, ...] = (256, 256, 256)
    """Centralized Q-critic hidden layer widths (as the MAPPO critic)."""
    actor_learning_rate: float = 1e-4
    """Adam learning rate of the actor."""
    critic_learning_rate: float = 1e-3
    """Adam learning rate of the critic."""
    gamma: float = 0.99
    """Discount factor."""
    tau: float = 0.01
    """Soft target-update rate."""
    buffer_size: int = 100_000
    """Replay capacity in swarm transitions (one slot of all UAVs each)."""
    batch_size: int = 256
    """B_batch transitions per gradient step."""
    learning_starts: int = 400
    """Swarm transitions collected before the first update."""
    train_freq: int = 1
    """Updates every ``train_freq`` slots or missions (``train_freq_unit``)."""
    train_freq_unit: Literal["slot", "mission"] = "mission"
    """``mission`` (default): the paper's complexity ``O(E B_batch U (C_actor + C_Q))``, one
    update per episode; ``slot``: DDPG's schedule, one update every slot, 40 per mission
    (MODEL.md, "MADDPG")."""
    gradient_steps: int = 1
    """Gradient steps per update."""
    gumbel_temperature: float = 1.0
    """Temperature of the Gumbel-softmax relaxation of every discrete head."""
    max_grad_norm: float = 0.5
    """Gradient clipping of actor and critic."""
    rank_feature: bool | None = None
    """MADDPG's own choice of the swarm-rank observation; None follows ``train.rank_feature``.
    The quick profile sets it false: MADDPG keeps the observation its results were measured
    with (MODEL.md)."""

    def __post_init__(self) -> None:
        _require(all(w >= 1 for w in self.actor_hidden), "maddpg.actor_hidden", "widths >= 1")
        _require(all(w >= 1 for w in self.critic_hidden), "maddpg.critic_hidden", "widths >= 1")
        _positive("maddpg.actor_learning_rate", self.actor_learning_rate)
        _positive("maddpg.critic_learning_rate", self.critic_learning_rate)
        _require(0 <= self.gamma <= 1, "maddpg.gamma", f"must be in [0, 1], got {self.gamma}")
        _require(0 < self.tau <= 1, "maddpg.tau", f"must be in (0, 1], got {self.tau}")
        _require(self.buffer_size >= 1, "maddpg.buffer_size", "must be >= 1")
        _require(self.batch_size >= 1, "maddpg.batch_size", "must be >= 1")
        _require(self.learning_starts >= 0, "maddpg.learning_starts", "must be >= 0")
        _require(self.train_freq >= 1, "maddpg.train_freq", "must be >= 1")
        _require(self.gradient_steps >= 1, "maddpg.gradient_steps", "must be >= 1")
        _positive("maddpg.gumbel_temperature", self.gumbel_temperature)
        _positive("maddpg.max_grad_norm", self.max_grad_norm)


@dataclass(frozen=True)
class Config:
    """A whole run: the scenario, its channel knowledge map, training and baseline settings."""

    scenario: ScenarioConfig = field(default_factory=ScenarioConfig)
    ckm: CKMConfig = field(default_factory=CKMConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    ao: AOConfig = field(default_factory=AOConfig)
    maddpg: MADDPGConfig = field(default_factory=MADDPGConfig)


# --------------------------------------------------------------------------------------
# Dict / YAML conversion with strict checking
# --------------------------------------------------------------------------------------

T = TypeVar("T")


def _type_name(tp: Any) -> str:
    return getattr(tp, "__name__", None) or str(tp).replace("typing.", "")


def _convert(tp: Any, value: Any, key: str) -> Any:
    """Check ``value`` against the type hint ``tp`` and convert lists to tuples."""
    origin = get_origin(tp)
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):  # a hint: a class, not an instance
        if not isinstance(value, dict):
            raise ConfigError(f"{key}: expected a mapping, got {type(value).__name__}")
        return _build(tp, value, key)
    if origin in (Union, types.UnionType):
        args = get_args(tp)
        if value is None and type(None) in args:
            return None
        errors = []
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _convert(arg, value, key)
            except ConfigError as exc:
                errors.append(str(exc))
        raise ConfigError(errors[0] if len(errors) == 1 else f"{key}: {'; '.join(errors)}")
    if origin is Literal:
        allowed = get_args(tp)
        if value not in allowed:
            raise ConfigError(f"{key}: must be one of {list(allowed)}, got {value!r}")
        return value
    if origin is tuple:
        args = get_args(tp)
        if not isinstance(value, list | tuple):
            raise ConfigError(f"{key}: expected a list, got {type(value).__name__}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(args[0], v, f"{key}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise ConfigError(f"{key}: expected {len(args)} values, got {len(value)}")
        pairs = enumerate(zip(args, value, strict=True))
        return tuple(_convert(a, v, f"{key}[{i}]") for i, (a, v) in pairs)
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{key}: expected a bool, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{key}: expected an int, got {value!r}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{key}: expected a number, got {value!r}")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{key}: expected a string, got {value!r}")
        return value
    raise ConfigError(f"{key}: unsupported field type {_type_name(tp)}")  # pragma: no cover


def _build(cls: type[T], data: dict[str, Any], prefix: str) -> T:
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(set(data) - names)
    if unknown:
        where = f"{prefix}." if prefix else ""
        raise ConfigError(
            f"{where}{unknown[0]}: unknown key (valid keys: {', '.join(sorted(names))})"
        )
    kwargs = {}
    for name, value in data.items():
        key = f"{prefix}.{name}" if prefix else name
        kwargs[name] = _convert(hints[name], value, key)
    return cls(**kwargs)


def from_dict(cls: type[T], data: dict[str, Any]) -> T:
    """Build the dataclass ``cls`` from a nested mapping, checking keys, types and values.

    Missing keys take their defaults. Raises :class:`ConfigError` naming the dotted key.
    """
    if not isinstance(data, dict):
        raise ConfigError(f"top level: expected a mapping, got {type(data).__name__}")
    return _build(cls, data, "")


def to_dict(obj: Any) -> Any:
    """The nested plain-Python form (lists, not tuples) of a config, ready for YAML."""
    if dataclasses.is_dataclass(obj):
        return {f.name: to_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, tuple):
        return [to_dict(v) for v in obj]
    return obj


def differing_keys(a: Any, b: Any, prefix: str = "") -> list[tuple[str, Any, Any]]:
    """``(dotted key, value in a, value in b)`` wherever two nested mappings (:func:`to_dict`
    of two configurations) differ, in sorted key order; a key one of them lacks is None there.
    """
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for key in sorted(set(a) | set(b)):
            out += differing_keys(a.get(key), b.get(key), f"{prefix}.{key}" if prefix else key)
        return out
    return [] if a == b else [(prefix, a, b)]


def _deep_merge(base: dict[str, Any], extra: dict[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for k, v in extra.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = _deep_merge(out[k], v)
        else:
            out[k] = v
    return out


def apply_overrides(data: dict[str, Any], overrides: list[str]) -> dict[str, Any]:
    """Apply ``key.sub=value`` strings (values parsed as YAML) to a nested mapping."""
    out = dict(data)
    for item in overrides:
        if "=" not in item:
            raise ConfigError(f"override {item!r}: expected key=value")
        key, raw = item.split("=", 1)
        key = key.strip()
        if not key or any(not part for part in key.split(".")):
            raise ConfigError(f"override {item!r}: empty key")
        try:
            value = _safe_load(raw)
        except yaml.YAMLError as exc:
            raise ConfigError(f"{key}: cannot parse value {raw!r}: {_yaml_problem(exc)}") from None
        nested: Any = value
        for part in reversed(key.split(".")):
            nested = {part: nested}
        out = _deep_merge(out, nested)
    return out


PROFILES = ("paper", "quick", "swarm20")
"""The embedded configuration profiles (``sagin/configs/<name>.yaml``)."""


class _Loader(yaml.SafeLoader):
    """SafeLoader that reads ``6.7e9`` (YAML 1.2 floats) as a float, not a string; keeps
    timestamps as strings (``epoch_utc: 2026-03-20T04:00:00`` is the documented form, not a
    ``datetime``); and refuses a key given twice in one mapping (YAML's last-wins would drop
    the first value silently)."""

    # The ignore: types-PyYAML declares this class attribute of PyYAML's as an instance one.
    yaml_implicit_resolvers: ClassVar[dict[Any, list[Any]]] = {  # type: ignore[misc]
        first: [(tag, rx) for tag, rx in resolvers if tag != "tag:yaml.org,2002:timestamp"]
        for first, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()
    }

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
        seen: set[Any] = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=True)
            if key in seen:
                raise yaml.constructor.ConstructorError(
                    None, None, f"duplicate key {key!r}", key_node.start_mark
                )
            seen.add(key)
        return super().construct_mapping(node, deep=deep)


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(
        r"^(?:[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?(?:[eE][-+]?[0-9]+)"
        r"|[-+]?(?:[0-9][0-9_]*)\.[0-9_]*"
        r"|[-+]?\.[0-9_]+(?:[eE][-+]?[0-9]+)?"
        r"|[-+]?\.(?:inf|Inf|INF)|\.(?:nan|NaN|NAN))$"
    ),
    list("-+0123456789."),
)


def _safe_load(text: str) -> Any:
    return yaml.load(text, Loader=_Loader)


def _yaml_problem(exc: yaml.YAMLError) -> str:
    """One line for a YAML error: its problem and where (line, column)."""
    if isinstance(exc, yaml.MarkedYAMLError) and exc.problem_mark is not None:
        m = exc.problem_mark
        return f"{exc.problem} (line {m.line + 1}, column {m.column + 1})"
    return " ".join(str(exc).split())


def _read_yaml(text: str, source: str) -> dict[str, Any]:
    try:
        data = _safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(f"{source}: not valid YAML: {_yaml_problem(exc)}") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: top level must be a mapping")
    return data


def load_config_file(path: str | Path) -> Config:
    """A resolved configuration saved as YAML (a run's ``config.yaml``), with no profile under
    it: keys added to the project since it was written take their defaults.

    :raises ConfigError: naming the file and what is wrong with it (missing, not UTF-8, not
        YAML, not a mapping, or the key that is invalid).
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such file") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{path}: not UTF-8 text ({exc.reason})") from None
    except OSError as exc:
        raise ConfigError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    data = _read_yaml(text, str(path))
    try:
        return from_dict(Config, data)
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None


def profile_dict(name: str) -> dict[str, Any]:
    """The nested mapping of an embedded profile (one of :data:`PROFILES`)."""
    if name not in PROFILES:
        raise ConfigError(f"profile: unknown profile {name!r} (choose from {list(PROFILES)})")
    text = resources.files("sagin.configs").joinpath(f"{name}.yaml").read_text()
    return _read_yaml(text, f"profile {name}")


MEMORY_BASE_BYTES = 600 * 2**20
"""Resident memory of a run before its configuration-dependent arrays (Python, torch, the
CKM): ~540 MB measured for a paper-profile training process."""
MEMORY_PER_REALIZATION_UAV_BYTES = 1024
"""Working set of one slot's link layer per fast-fading realization and UAV: 350 B measured
(U = 20, N_ff = 20 000), with margin."""
MEMORY_PER_SLOT_SATELLITE_BYTES = 4096
"""Ephemerides and their derived geometry per slot instant and satellite: 3.2 kB measured
(10^6 slots, 2 satellites), with margin."""


def estimated_memory_bytes(cfg: Config) -> dict[str, int]:
    """The configuration-dependent memory of a run, by the key that drives each term [B]."""
    sc = cfg.scenario
    return {
        "base": MEMORY_BASE_BYTES,
        "scenario.channel.num_realizations": MEMORY_PER_REALIZATION_UAV_BYTES
        * sc.channel.num_realizations
        * sc.uav.count,
        "scenario.mission.num_slots": MEMORY_PER_SLOT_SATELLITE_BYTES
        * (sc.mission.num_slots + 1)
        * max(1, sc.leo.count),
    }


def _machine_memory_bytes() -> int | None:
    try:
        return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):  # not POSIX: no check
        return None


def check_memory(cfg: Config, available: int | None = None) -> None:
    """Refuse a configuration whose estimated memory exceeds 90 % of the machine's, naming the
    key of the largest term and the sizes (it used to die with MemoryError at the
    first step)."""
    have = _machine_memory_bytes() if available is None else available
    if have is None:
        return
    terms = estimated_memory_bytes(cfg)
    need = sum(terms.values())
    if need > 0.9 * have:
        key = max((k for k in terms if k != "base"), key=terms.__getitem__)
        raise ConfigError(
            f"{key}: this configuration needs about {need / 2**30:.1f} GiB "
            f"({terms[key] / 2**30:.1f} GiB from this key), more than 90 % of this machine's "
            f"{have / 2**30:.1f} GiB"
        )


def load_config(
    profile: str = "paper",
    config_file: str | Path | None = None,
    overrides: list[str] | None = None,
) -> Config:
    """Resolve a run's configuration: embedded profile, then a YAML file, then ``key=value``s.

    :param profile: embedded profile, one of :data:`PROFILES`.
    :param config_file: optional YAML file whose keys override the profile's.
    :param overrides: optional ``dotted.key=value`` strings applied last.
    """
    data = profile_dict(profile)
    if config_file is not None:
        path = Path(config_file)
        if not path.is_file():
            raise ConfigError(f"config file {str(path)!r}: no such file")
        try:
            text = path.read_text(encoding="utf-8")
        except UnicodeDecodeError as exc:
            raise ConfigError(f"config file {str(path)!r}: not UTF-8 text ({exc.reason})") from None
        data = _deep_merge(data, _read_yaml(text, str(path)))
    if overrides:
        data = apply_overrides(data, overrides)
    cfg = from_dict(Config, data)
    check_memory(cfg)
    return cfg
