"""LEO ephemerides with SGP4, expressed in the scenario's local ENU frame.

Frames
------
TEME
    True Equator, Mean Equinox: the quasi-inertial frame of SGP4's output positions.
ECEF
    Earth-centred, Earth-fixed, obtained from TEME by a rotation about z by the Greenwich
    mean sidereal time (IAU-82, the formula SGP4 assumes). Polar motion (< 20 m at the
    surface) is neglected: this is the pseudo Earth-fixed frame (PEF), not ITRF.
ENU
    Local frame of the service area: x east, y north, z up [m]. Its origin is the geodetic
    point ``(latitude_deg, longitude_deg, altitude_m)`` on the WGS84 ellipsoid; z is the
    ellipsoid normal there.

Time
----
Instants are UTC. GMST needs UT1; :func:`satellite_positions_enu_m` takes UT1 = UTC unless
given ``ut1_minus_utc_s`` (|UT1 - UTC| < 0.9 s turns a 550 km satellite by up to ~450 m
about the Earth's axis; at the default 2026 epoch UT1 - UTC = +0.05 s, ~26 m).

Generated orbits
----------------
:func:`circular_orbit_tle` writes the TLE of a circular orbit whose plane contains, at the
epoch, the point at orbit altitude on the site's vertical, so that a pass offset of 0 puts
the satellite at the zenith at the epoch.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from datetime import UTC, datetime

import numpy as np
from numpy.typing import ArrayLike, NDArray
from sgp4.api import SGP4_ERRORS, Satrec, SatrecArray, jday
from sgp4.earth_gravity import wgs72

from sagin.config import ScenarioConfig
from sagin.config.scenario import parse_epoch_utc

__all__ = [
    "WGS84_A_M",
    "WGS84_F",
    "circular_orbit_tle",
    "ecef_to_enu_m",
    "elevation_deg",
    "geodetic_to_ecef_m",
    "gmst_rad",
    "julian_date",
    "load_tle_file",
    "parse_tle_lines",
    "satellite_positions_enu_m",
    "scenario_ephemeris_enu_m",
    "scenario_tles",
    "teme_to_ecef_m",
    "tle_checksum",
]

WGS84_A_M = 6378137.0  # WGS84 semi-major axis [m]
WGS84_F = 1.0 / 298.257223563  # WGS84 flattening
_WGS84_E2 = WGS84_F * (2.0 - WGS84_F)  # first eccentricity squared
_DAY_S = 86400.0
_TLE_COLUMNS = 69

TlePair = tuple[str, str]
"""A two-line element set ``(line1, line2)``, each 69 characters."""


def julian_date(epoch: datetime) -> tuple[float, float]:
    """Two-part Julian date ``(jd, fr)`` [days] of ``epoch`` (naive = UTC)."""
    t = epoch.replace(tzinfo=UTC) if epoch.tzinfo is None else epoch
    t = t.astimezone(UTC)
    return jday(t.year, t.month, t.day, t.hour, t.minute, t.second + t.microsecond * 1e-6)


def gmst_rad(jd: ArrayLike, fr: ArrayLike) -> NDArray[np.float64]:
    """Greenwich mean sidereal time, IAU-82 (SGP4's ``gstime``, vectorized).

    ``jd``, ``fr`` (float64 arrays, broadcastable, days) are the two-part UT1 Julian date;
    returns GMST in [0, 2 pi) [rad], float64, of their broadcast shape.
    """
    t = ((np.asarray(jd, np.float64) - 2451545.0) + np.asarray(fr, np.float64)) / 36525.0
    gmst_s = ((-6.2e-6 * t + 0.093104) * t + 876600.0 * 3600.0 + 8640184.812866) * t
    return np.mod((gmst_s + 67310.54841) * (2.0 * np.pi / _DAY_S), 2.0 * np.pi)


def geodetic_to_ecef_m(
    lat_deg: ArrayLike, lon_deg: ArrayLike, alt_m: ArrayLike
) -> NDArray[np.float64]:
    """WGS84 geodetic coordinates to ECEF.

    Parameters
    ----------
    lat_deg, lon_deg, alt_m : array_like, float64, broadcastable to (...), deg, deg, m
        Geodetic latitude, longitude and height above the ellipsoid.

    Returns
    -------
    ndarray, float64, shape (..., 3), m
        ECEF position (x towards latitude 0, longitude 0; z towards the north pole).
    """
    lat = np.radians(np.asarray(lat_deg, np.float64))
    lon = np.radians(np.asarray(lon_deg, np.float64))
    h = np.asarray(alt_m, np.float64)
    n = WGS84_A_M / np.sqrt(1.0 - _WGS84_E2 * np.sin(lat) ** 2)  # prime vertical radius
    x = (n + h) * np.cos(lat) * np.cos(lon)
    y = (n + h) * np.cos(lat) * np.sin(lon)
    z = (n * (1.0 - _WGS84_E2) + h) * np.sin(lat)
    return np.stack(np.broadcast_arrays(x, y, z), axis=-1)


def _enu_rotation(lat_deg: float, lon_deg: float) -> NDArray[np.float64]:
    """(3, 3) matrix whose rows are the ECEF unit vectors east, north, up at a point."""
    lat, lon = math.radians(lat_deg), math.radians(lon_deg)
    sl, cl, so, co = math.sin(lat), math.cos(lat), math.sin(lon), math.cos(lon)
    return np.array([[-so, co, 0.0], [-sl * co, -sl * so, cl], [cl * co, cl * so, sl]])


def ecef_to_enu_m(
    r_ecef_m: ArrayLike, lat_deg: float, lon_deg: float, alt_m: float
) -> NDArray[np.float64]:
    """ECEF positions to the ENU frame whose origin is the geodetic point given.

    Parameters
    ----------
    r_ecef_m : array_like, float64, shape (..., 3), m
        ECEF positions.
    lat_deg, lon_deg, alt_m : float, deg, deg, m
        WGS84 geodetic coordinates of the ENU origin.

    Returns
    -------
    ndarray, float64, shape (..., 3), m
        (east, north, up) relative to the origin.
    """
    d = np.asarray(r_ecef_m, np.float64) - geodetic_to_ecef_m(lat_deg, lon_deg, alt_m)
    return d @ _enu_rotation(lat_deg, lon_deg).T


def teme_to_ecef_m(r_teme_m: ArrayLike, jd: ArrayLike, fr: ArrayLike) -> NDArray[np.float64]:
    """Rotate TEME positions about z by GMST into the Earth-fixed frame.

    Polar motion is neglected (the result is PEF, within ~20 m of ITRF at the surface).

    Parameters
    ----------
    r_teme_m : array_like, float64, shape (..., T, 3), m
        TEME positions at T instants.
    jd, fr : array_like, float64, shape (T,) (or broadcastable), days
        Two-part UT1 Julian date of each instant.

    Returns
    -------
    ndarray, float64, shape (..., T, 3), m
        Earth-fixed positions.
    """
    r = np.asarray(r_teme_m, np.float64)
    theta = gmst_rad(jd, fr)
    c, s = np.cos(theta), np.sin(theta)
    x, y = r[..., 0], r[..., 1]
    return np.stack(np.broadcast_arrays(c * x + s * y, c * y - s * x, r[..., 2]), axis=-1)


def elevation_deg(sat_enu_m: ArrayLike, point_enu_m: ArrayLike) -> NDArray[np.float64]:
    """Elevation [deg] of satellites seen from points, both in the ENU frame.

    ``sat_enu_m`` and ``point_enu_m`` (float64, shapes (..., 3) broadcastable, m) give a
    float64 array of the broadcast shape without the last axis, in [-90, 90] deg. Every
    point's vertical is taken as the z axis (flat Earth: ~0.009 deg per km from the origin).
    """
    d = np.asarray(sat_enu_m, np.float64) - np.asarray(point_enu_m, np.float64)
    return np.degrees(np.arctan2(d[..., 2], np.hypot(d[..., 0], d[..., 1])))


def tle_checksum(line: str) -> int:
    """Mod-10 checksum of a TLE line's first 68 columns: digits count, '-' counts 1."""
    return sum(int(c) if c.isdigit() else c == "-" for c in line[:68]) % 10


def circular_orbit_tle(
    epoch: datetime,
    altitude_m: float,
    inclination_deg: float,
    site_lat_deg: float,
    site_lon_deg: float,
    pass_offset_deg: float = 0.0,
    catalog_number: int = 90001,
) -> TlePair:
    """TLE of a circular orbit over a site, the satellite ``pass_offset_deg`` past it.

    At the epoch the orbit plane contains the point P at ``altitude_m`` on the site's
    geodetic vertical, on an ascending (northbound) pass; the satellite is
    ``pass_offset_deg`` (angle at the Earth's centre, along the orbit, in the direction of
    motion) past P, so offset 0 is the zenith (to ~0.2 deg: the mean anomaly is corrected
    for SGP4's along-track short-period terms, not the cross-track ones). RAAN and mean
    anomaly follow from P's TEME direction (GMST of the epoch with UT1 = UTC).
    Eccentricity, argument of perigee, drag and BSTAR are 0; the mean motion is Keplerian,
    ``sqrt(mu / a^3)`` with SGP4's WGS72 ``mu`` and ``a = 6378.135 km + altitude_m``.

    Parameters
    ----------
    epoch : datetime
        TLE epoch (naive = UTC), written to 1e-8 day (< 1 ms).
    altitude_m, inclination_deg : float, m, deg
        Orbit altitude above the WGS72 equatorial radius, and inclination in [0, 180].
    site_lat_deg, site_lon_deg : float, deg
        WGS84 geodetic site coordinates; ``|lat| <= min(i, 180 - i)`` is required.
    pass_offset_deg : float, deg
        Angle along the orbit from P to the satellite at the epoch.
    catalog_number : int
        NORAD catalog number, 0..99999.

    Returns
    -------
    (str, str)
        Lines 1 and 2, 69 columns each, with valid checksums.

    Raises
    ------
    ValueError
        If the orbit cannot reach the site's latitude or an argument is out of range.
    """
    t = _checked_orbit(epoch, altitude_m, inclination_deg, site_lat_deg, catalog_number)
    day = 1.0 + (t - datetime(t.year, 1, 1, tzinfo=UTC)).total_seconds() / _DAY_S
    jd, fr = julian_date(t)
    # P's right ascension and declination in TEME (ECEF rotated by -GMST).
    p_ecef = geodetic_to_ecef_m(site_lat_deg, site_lon_deg, altitude_m)
    ra = math.atan2(p_ecef[1], p_ecef[0]) + float(gmst_rad(jd, fr))
    dec = math.atan2(p_ecef[2], math.hypot(p_ecef[0], p_ecef[1]))
    inc = math.radians(inclination_deg)
    # Argument of latitude u0 of P, ascending: sin(dec) = sin(i) sin(u0).
    ratio = math.sin(dec) / math.sin(inc) if math.sin(inc) > 1e-12 else 0.0
    u0 = math.asin(max(-1.0, min(1.0, ratio)))
    raan = ra - math.atan2(math.cos(inc) * math.sin(u0), math.cos(u0))
    u_target = u0 + math.radians(pass_offset_deg)
    a_km = wgs72.radiusearthkm + altitude_m * 1e-3
    n_rev_day = math.sqrt(wgs72.mu / a_km**3) * _DAY_S / (2.0 * math.pi)

    def lines(mean_anomaly: float) -> TlePair:
        return _circular_tle_lines(
            catalog_number, t, day, inclination_deg, raan, mean_anomaly, n_rev_day
        )

    # Short-period terms put SGP4's satellite ~1 s off its mean position: shift the mean
    # anomaly until SGP4's argument of latitude at the epoch is u_target.
    node = (math.cos(raan), math.sin(raan), 0.0)
    quad = (-math.sin(raan) * math.cos(inc), math.cos(raan) * math.cos(inc), math.sin(inc))
    mean_anomaly = u_target
    for _ in range(2):
        err, r_km, _ = Satrec.twoline2rv(*lines(mean_anomaly)).sgp4(jd, fr)
        if err:
            raise ValueError(f"SGP4 cannot propagate the orbit: {SGP4_ERRORS.get(err, err)}")
        u_sgp4 = math.atan2(np.dot(r_km, quad), np.dot(r_km, node))
        mean_anomaly += math.remainder(u_target - u_sgp4, 2.0 * math.pi)
    return lines(mean_anomaly)


def _checked_orbit(
    epoch: datetime,
    altitude_m: float,
    inclination_deg: float,
    site_lat_deg: float,
    catalog_number: int,
) -> datetime:
    """The epoch as an aware UTC datetime, or ValueError for an argument of
    :func:`circular_orbit_tle` out of range."""
    if not 0.0 <= inclination_deg <= 180.0:
        raise ValueError(f"inclination {inclination_deg} deg outside [0, 180]")
    if not 0 <= catalog_number <= 99999:
        raise ValueError(f"catalog number {catalog_number} does not fit 5 digits")
    if not altitude_m > 0.0:
        raise ValueError(f"altitude {altitude_m} m must be > 0")
    max_lat = min(inclination_deg, 180.0 - inclination_deg)
    if abs(site_lat_deg) > max_lat:
        raise ValueError(
            f"site latitude {site_lat_deg} deg is out of reach of an orbit inclined "
            f"{inclination_deg} deg (needs |latitude| <= {max_lat} deg)"
        )
    t = (epoch.replace(tzinfo=UTC) if epoch.tzinfo is None else epoch).astimezone(UTC)
    if not 1957 <= t.year <= 2056:
        raise ValueError(f"TLE epoch year {t.year} outside the two-digit range 1957-2056")
    return t


def _circular_tle_lines(
    catalog_number: int,
    t: datetime,
    day: float,
    inclination_deg: float,
    raan_rad: float,
    mean_anomaly_rad: float,
    n_rev_day: float,
) -> TlePair:
    """Lines 1 and 2, with checksums, of a circular orbit (eccentricity, argument of perigee,
    drag and BSTAR 0) at epoch ``t`` (day of year ``day``)."""

    def angle(x_rad: float) -> str:
        return f"{round(math.degrees(x_rad) % 360.0, 4) % 360.0:8.4f}"

    body1 = (
        f"1 {catalog_number:05d}U 00000A   {t.year % 100:02d}{day:012.8f}"
        "  .00000000  00000-0  00000-0 0  999"
    )
    body2 = (
        f"2 {catalog_number:05d} {inclination_deg:8.4f} {angle(raan_rad)} 0000000 "
        f"{angle(0.0)} {angle(mean_anomaly_rad)} {n_rev_day:11.8f}    0"
    )
    return body1 + str(tle_checksum(body1)), body2 + str(tle_checksum(body2))


def _check_line(line: str, number: int, where: str) -> None:
    if not line.startswith(f"{number} "):
        raise ValueError(f"{where}: expected TLE line {number}, got {line[:20]!r}")
    if len(line) != _TLE_COLUMNS:
        raise ValueError(f"{where}: TLE line {number} has {len(line)} columns, expected 69")
    if not line[68].isdigit() or int(line[68]) != tle_checksum(line):
        raise ValueError(
            f"{where}: bad checksum on TLE line {number}: "
            f"column 69 is {line[68]!r}, computed {tle_checksum(line)}"
        )


def parse_tle_lines(text: str, source: str = "<string>") -> list[TlePair]:
    """Parse element sets in 2-line or 3-line (name line first) format.

    Blank lines are skipped; where line 1 may come, a line starting with neither ``"1 "``
    nor ``"2 "`` is a name line (dropped). Errors read ``"<source>:<line no>: <reason>"``
    (ValueError): wrong line number or column count, bad checksum, catalog numbers that
    differ, fields SGP4 rejects, or a truncated file.

    Returns
    -------
    list of (str, str)
        The ``(line1, line2)`` pairs, in file order.
    """
    lines = [(i + 1, s.rstrip()) for i, s in enumerate(text.splitlines()) if s.strip()]
    pairs: list[TlePair] = []
    k = 0
    while k < len(lines):
        if not lines[k][1].startswith(("1 ", "2 ")):
            k += 1  # name line
        if k + 1 >= len(lines):
            no = lines[min(k, len(lines) - 1)][0]
            raise ValueError(f"{source}:{no}: truncated file: element set without line 2")
        (no1, l1), (no2, l2) = lines[k], lines[k + 1]
        _check_line(l1, 1, f"{source}:{no1}")
        _check_line(l2, 2, f"{source}:{no2}")
        if l1[2:7] != l2[2:7]:
            raise ValueError(f"{source}:{no2}: catalog number {l2[2:7]!r} is not {l1[2:7]!r}")
        try:
            err = Satrec.twoline2rv(l1, l2).error
        except ValueError as exc:
            raise ValueError(f"{source}:{no1}: SGP4 cannot read the element set: {exc}") from None
        if err:
            msg = SGP4_ERRORS.get(err, err)
            raise ValueError(f"{source}:{no1}: SGP4 rejects the element set: {msg}")
        pairs.append((l1, l2))
        k += 2
    return pairs


def load_tle_file(path: str | os.PathLike[str]) -> list[TlePair]:
    """Read a TLE file (see :func:`parse_tle_lines`); errors name ``path`` and the line."""
    with open(path, encoding="ascii", errors="replace") as f:
        return parse_tle_lines(f.read(), str(path))


def satellite_positions_enu_m(
    tles: Sequence[TlePair],
    epoch: datetime,
    times_s: ArrayLike,
    lat_deg: float,
    lon_deg: float,
    alt_m: float,
    *,
    ut1_minus_utc_s: ArrayLike = 0.0,
) -> NDArray[np.float64]:
    """Propagate all satellites with SGP4 and express them in the site's ENU frame.

    Parameters
    ----------
    tles : sequence of (str, str), length S
        Element sets (their epochs need not equal ``epoch``).
    epoch : datetime
        Reference instant (naive = UTC).
    times_s : array_like, float64, shape (T,), s
        Instants after ``epoch``.
    lat_deg, lon_deg, alt_m : float, deg, deg, m
        WGS84 geodetic coordinates of the ENU origin.
    ut1_minus_utc_s : array_like, float64, shape () or (T,), s, keyword-only
        UT1 - UTC used for GMST (default 0; see the module docstring).

    Returns
    -------
    ndarray, float64, shape (S, T, 3), m
        Satellite positions (east, north, up).

    Raises
    ------
    RuntimeError
        If SGP4 fails for a satellite and instant; names both and the reason.
    """
    t_s = np.atleast_1d(np.asarray(times_s, np.float64))
    if t_s.ndim != 1:
        raise ValueError(f"times_s must be 1-D, got shape {t_s.shape}")
    jd0, fr0 = julian_date(epoch)
    jd = np.full(t_s.shape, jd0)
    fr = fr0 + t_s / _DAY_S
    err, r_teme_km, _ = SatrecArray([Satrec.twoline2rv(*tle) for tle in tles]).sgp4(jd, fr)
    if np.any(err):
        s, k = np.argwhere(err)[0]
        code = int(err[s, k])
        raise RuntimeError(
            f"SGP4 failed for satellite {s} (catalog {tles[s][0][2:7].strip()}) at "
            f"t = {t_s[k]:g} s: error {code}, {SGP4_ERRORS.get(code, 'unknown error')}"
        )
    fr_ut1 = fr + np.asarray(ut1_minus_utc_s, np.float64) / _DAY_S
    r_ecef_m = teme_to_ecef_m(r_teme_km * 1e3, jd, fr_ut1)  # (S, T, 3)
    return ecef_to_enu_m(r_ecef_m, lat_deg, lon_deg, alt_m)


def scenario_tles(cfg: ScenarioConfig) -> list[TlePair]:
    """The scenario's element sets: from ``cfg.leo.tle_file`` if set, else generated.

    Generated sets (:func:`circular_orbit_tle`) take ``cfg.leo``'s altitude, inclination
    and pass offsets, the mission epoch, the area's site and catalog numbers 90001, ....
    A relative ``tle_file`` is read from the working directory; a malformed file or one
    without exactly ``cfg.leo.count`` sets raises ValueError.
    """
    leo, area = cfg.leo, cfg.area
    if leo.tle_file is not None:
        tles = load_tle_file(leo.tle_file)
        if len(tles) != leo.count:
            raise ValueError(
                f"{leo.tle_file}: holds {len(tles)} element sets, but scenario.leo.count "
                f"is {leo.count}"
            )
        return tles
    epoch = parse_epoch_utc(cfg.mission.epoch_utc)
    return [
        circular_orbit_tle(
            epoch,
            leo.altitude_m,
            leo.inclination_deg,
            area.latitude_deg,
            area.longitude_deg,
            offset,
            catalog_number=90001 + k,
        )
        for k, offset in enumerate(leo.pass_offsets_deg)
    ]


def scenario_ephemeris_enu_m(cfg: ScenarioConfig) -> NDArray[np.float64]:
    """Satellite positions at the N + 1 slot instants ``n * slot_s``, n = 0..N.

    Returns
    -------
    ndarray, float64, shape (S, N + 1, 3), m
        ENU positions; S = ``cfg.leo.count``, N = ``cfg.mission.num_slots``.
    """
    m, a = cfg.mission, cfg.area
    times_s = np.arange(m.num_slots + 1, dtype=np.float64) * m.slot_s
    epoch = parse_epoch_utc(m.epoch_utc)
    tles = scenario_tles(cfg)
    return satellite_positions_enu_m(
        tles, epoch, times_s, a.latitude_deg, a.longitude_deg, a.altitude_m
    )
