"""Tests of sagin.phy.ephemeris: TLE generation and parsing, frames, and SGP4 -> ENU positions."""

from __future__ import annotations

import math
import re
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import pytest
from sgp4.api import Satrec
from sgp4.propagation import gstime

from sagin.config import ScenarioConfig, load_config
from sagin.config.scenario import parse_epoch_utc
from sagin.phy.ephemeris import (
    circular_orbit_tle,
    ecef_to_enu_m,
    elevation_deg,
    geodetic_to_ecef_m,
    gmst_rad,
    julian_date,
    load_tle_file,
    parse_tle_lines,
    satellite_positions_enu_m,
    scenario_ephemeris_enu_m,
    scenario_tles,
    tle_checksum,
)

EARTH_ROTATION_RAD_S = 7.292115e-5  # WGS84 [rad/s]


@pytest.fixture(scope="module")
def cfg() -> ScenarioConfig:
    return load_config("paper").scenario


def _site(cfg: ScenarioConfig) -> tuple[float, float, float]:
    return cfg.area.latitude_deg, cfg.area.longitude_deg, cfg.area.altitude_m


def _epoch(cfg: ScenarioConfig) -> datetime:
    return parse_epoch_utc(cfg.mission.epoch_utc)


# --------------------------------------------------------------------------------------
# Generated TLEs
# --------------------------------------------------------------------------------------


def test_generated_tles_are_valid_and_at_the_right_altitude(cfg: ScenarioConfig) -> None:
    tles = scenario_tles(cfg)
    assert len(tles) == cfg.leo.count
    jd0, fr0 = julian_date(_epoch(cfg))
    for k, (l1, l2) in enumerate(tles):
        for number, line in ((1, l1), (2, l2)):
            assert len(line) == 69
            assert line.startswith(f"{number} {90001 + k:05d}")
            assert int(line[68]) == tle_checksum(line)
        sat = Satrec.twoline2rv(l1, l2)
        assert sat.error == 0 and sat.satnum == 90001 + k
        assert sat.ecco == 0.0 and math.degrees(sat.inclo) == pytest.approx(53.0, abs=1e-4)
        assert (sat.jdsatepoch - jd0) + (sat.jdsatepochF - fr0) == pytest.approx(0, abs=1e-8)
        # One full orbit (~96 min): the radius stays near R_E + 550 km.
        t_s = np.linspace(0.0, 6000.0, 601)
        err, r_km, _ = sat.sgp4_array(np.full(t_s.shape, jd0), fr0 + t_s / 86400.0)
        assert not err.any()
        radius_km = np.linalg.norm(r_km, axis=-1)
        assert np.abs(radius_km - (6378.137 + 550.0)).max() < 20.0


@pytest.mark.parametrize(
    ("epoch", "lat_deg", "lon_deg", "inc_deg"),
    [
        (datetime(2026, 3, 20, 4, tzinfo=UTC), 32.06, 118.79, 53.0),
        (datetime(2031, 11, 2, 17, 33, 7, tzinfo=UTC), -41.3, -72.9, 97.6),
        (datetime(2024, 2, 29, 23, 59, 30, tzinfo=UTC), 0.0, 0.0, 0.0),
    ],
)
def test_pass_offset_geometry(
    epoch: datetime, lat_deg: float, lon_deg: float, inc_deg: float
) -> None:
    offsets_deg = (0.0, 20.0, -5.0)
    tles = [
        circular_orbit_tle(epoch, 550e3, inc_deg, lat_deg, lon_deg, off, 90001 + k)
        for k, off in enumerate(offsets_deg)
    ]
    pos = satellite_positions_enu_m(tles, epoch, [0.0, 10.0], lat_deg, lon_deg, 0.0)
    el = elevation_deg(pos, np.zeros(3))  # (3, 2)
    assert el[0, 0] > 89.0  # offset 0: at the zenith at the epoch
    # Offset 20 deg at the Earth's centre: spherical-Earth elevation, then moving away.
    r_e, r_s = 6371.0, 6371.0 + 550.0
    g = math.radians(20.0)
    expected = math.degrees(math.atan2(math.cos(g) - r_e / r_s, math.sin(g)))
    assert el[1, 0] == pytest.approx(expected, abs=0.5)
    assert el[1, 1] < el[1, 0]
    assert el[2, 1] > el[2, 0]  # a negative offset is approaching


def test_checksum_of_a_published_tle() -> None:
    # The ISS example of the TLE format description (CelesTrak / Wikipedia).
    l1 = "1 25544U 98067A   08264.51782528 -.00002182  00000-0 -11606-4 0  2927"
    l2 = "2 25544  51.6416 247.4627 0006703 130.5360 325.0288 15.72125391563537"
    assert (tle_checksum(l1), tle_checksum(l2)) == (7, 7)
    assert parse_tle_lines(f"ISS (ZARYA)\n{l1}\n{l2}\n", "iss") == [(l1, l2)]


def test_unreachable_latitude_is_refused() -> None:
    epoch = datetime(2026, 3, 20, tzinfo=UTC)
    with pytest.raises(ValueError, match=r"latitude 60\.0 deg is out of reach"):
        circular_orbit_tle(epoch, 550e3, 53.0, 60.0, 10.0)


# --------------------------------------------------------------------------------------
# The default scenario
# --------------------------------------------------------------------------------------


def test_default_scenario_keeps_a_satellite_visible(cfg: ScenarioConfig) -> None:
    eph = scenario_ephemeris_enu_m(cfg)
    n = cfg.mission.num_slots
    assert eph.shape == (cfg.leo.count, n + 1, 3) and eph.dtype == np.float64
    el = elevation_deg(eph, np.zeros(3))  # (S, N+1)
    assert (el.max(axis=0) > cfg.leo.min_elevation_deg).all()
    # Densely over the whole mission, and the slot instants are the same propagation.
    t_s = np.linspace(0.0, cfg.mission.duration_s, 401)
    dense = satellite_positions_enu_m(scenario_tles(cfg), _epoch(cfg), t_s, *_site(cfg))
    assert (elevation_deg(dense, np.zeros(3)).max(axis=0) > cfg.leo.min_elevation_deg).all()
    np.testing.assert_allclose(dense[:, ::10], eph, atol=1e-6)
    # Distinct satellites: far apart at every instant.
    assert (np.linalg.norm(dense[0] - dense[1], axis=-1) > 100e3).all()
    print(f"default elevations over the mission [deg]: {el.min(axis=1)} .. {el.max(axis=1)}")


def test_skyfield_agrees(cfg: ScenarioConfig) -> None:
    """Independent TEME -> ITRS -> topocentric chain (skyfield, IAU 2000 models).

    skyfield uses the same SGP4 library, so what is checked is the frame chain. Its
    builtin timescale knows UT1 - UTC (about +0.05 s here); told that, we agree to the
    millimetre. With our default UT1 = UTC, the satellite is rotated by
    ``dut1 * omega_E`` about the Earth's axis, i.e. up to ``|dut1| omega_E (R_E + h)``
    (~26 m); elevations then differ by < 0.01 deg.
    """
    skyfield_api = pytest.importorskip("skyfield.api")
    ts = skyfield_api.load.timescale(builtin=True)
    lat, lon, alt = _site(cfg)
    site = skyfield_api.wgs84.latlon(lat, lon, elevation_m=alt)
    ep = _epoch(cfg)
    t_s = np.arange(-600.0, 601.0, 10.0)
    t = ts.utc(ep.year, ep.month, ep.day, ep.hour, ep.minute, ep.second + t_s)
    tles = scenario_tles(cfg)
    ref_enu = []
    ref_el = []
    for l1, l2 in tles:
        el_a, az_a, dist = (skyfield_api.EarthSatellite(l1, l2, ts=ts) - site).at(t).altaz()
        e, a = el_a.radians, az_a.radians
        ref_enu.append(
            dist.m[:, None]
            * np.stack([np.cos(e) * np.sin(a), np.cos(e) * np.cos(a), np.sin(e)], axis=-1)
        )
        ref_el.append(el_a.degrees)
    ref = np.stack(ref_enu)  # (S, T, 3)

    exact = satellite_positions_enu_m(tles, ep, t_s, lat, lon, alt, ut1_minus_utc_s=t.dut1)
    err_exact_m = np.linalg.norm(exact - ref, axis=-1).max()
    assert err_exact_m < 0.01

    plain = satellite_positions_enu_m(tles, ep, t_s, lat, lon, alt)
    err_m = np.linalg.norm(plain - ref, axis=-1).max()
    bound_m = np.abs(t.dut1).max() * EARTH_ROTATION_RAD_S * (6378.137e3 + 560e3) + 0.01
    assert err_m < bound_m
    err_el_deg = np.abs(elevation_deg(plain, np.zeros(3)) - np.stack(ref_el)).max()
    assert err_el_deg < 0.01
    print(
        f"skyfield: {err_exact_m:.4f} m with UT1; {err_m:.2f} m (bound {bound_m:.2f} m), "
        f"{err_el_deg:.5f} deg with UT1 = UTC"
    )


def test_propagation_failure_is_reported() -> None:
    epoch = datetime(2026, 3, 20, tzinfo=UTC)
    l1, l2 = circular_orbit_tle(epoch, 550e3, 53.0, 32.0, 118.0)
    draggy = l1[:53] + " 50000-0" + l1[61:68]  # BSTAR 0.5 / earth radii: decays in days
    tles = [(l1, l2), (draggy + str(tle_checksum(draggy)), l2)]
    with pytest.raises(RuntimeError, match=r"satellite 1 .*error 6.*decayed"):
        satellite_positions_enu_m(tles, epoch, np.arange(40) * 86400.0, 32.0, 118.0, 0.0)


# --------------------------------------------------------------------------------------
# Frames and time
# --------------------------------------------------------------------------------------


def test_geodetic_ecef_enu() -> None:
    np.testing.assert_allclose(geodetic_to_ecef_m(0.0, 0.0, 0.0), [6378137.0, 0.0, 0.0])
    np.testing.assert_allclose(
        geodetic_to_ecef_m(90.0, 0.0, 0.0), [0.0, 0.0, 6356752.314245], atol=1e-6
    )
    lat, lon, alt = 32.06, 118.79, 12.0
    site = geodetic_to_ecef_m(lat, lon, alt)
    np.testing.assert_allclose(ecef_to_enu_m(site, lat, lon, alt), 0.0, atol=1e-6)
    up = ecef_to_enu_m(geodetic_to_ecef_m(lat, lon, alt + 1000.0), lat, lon, alt)
    np.testing.assert_allclose(up, [0.0, 0.0, 1000.0], atol=1e-6)
    # Vectorized: 1 arc-second east / north lands on +x / +y.
    pts = geodetic_to_ecef_m(np.array([[lat, lat + 1 / 3600]]), [[lon + 1 / 3600, lon]], alt)
    enu = ecef_to_enu_m(pts, lat, lon, alt)
    assert enu.shape == (1, 2, 3)
    assert enu[0, 0, 0] == pytest.approx(26.2, abs=0.1) and abs(enu[0, 0, 1]) < 1e-3
    assert enu[0, 1, 1] == pytest.approx(30.8, abs=0.1) and abs(enu[0, 1, 0]) < 1e-6


def test_gmst_matches_sgp4() -> None:
    jd = np.array([2451545.0, 2461119.5, 2440000.5])
    fr = np.array([0.0, 0.1666666, 0.73])
    ours = gmst_rad(jd, fr)
    for k in range(3):
        assert ours[k] == pytest.approx(gstime(jd[k] + fr[k]), abs=1e-9)


def test_elevation_broadcasts() -> None:
    sats = np.array([[[0.0, 0.0, 5e5], [5e5, 0.0, 5e5]]])  # (1, 2, 3)
    points = np.array([[[0.0, 0.0, 0.0]], [[0.0, 0.0, 5e5]]])  # (2, 1, 3)
    np.testing.assert_allclose(elevation_deg(sats, points), [[90.0, 45.0], [0.0, 0.0]])


# --------------------------------------------------------------------------------------
# TLE files
# --------------------------------------------------------------------------------------


def _write(path: Path, lines: list[str]) -> str:
    path.write_text("\n".join(lines) + "\n")
    return str(path)


def test_tle_files(cfg: ScenarioConfig, tmp_path: Path) -> None:
    tles = scenario_tles(cfg)
    named = ["SAT-A", *tles[0], "", "SAT-B", *tles[1]]
    good = _write(tmp_path / "good.tle", named)
    assert load_tle_file(good) == tles
    assert load_tle_file(_write(tmp_path / "two.tle", [*tles[0], *tles[1]])) == tles

    from_file = load_config("paper", overrides=[f"scenario.leo.tle_file={good}"]).scenario
    assert scenario_tles(from_file) == tles
    np.testing.assert_array_equal(
        scenario_ephemeris_enu_m(from_file), scenario_ephemeris_enu_m(cfg)
    )

    bad_digit = tles[1][1][:-1] + str((int(tles[1][1][-1]) + 1) % 10)
    bad = _write(tmp_path / "bad.tle", [*named[:-1], bad_digit])
    with pytest.raises(ValueError, match=rf"{re.escape(bad)}:7: bad checksum on TLE line 2"):
        load_tle_file(bad)

    cut = _write(tmp_path / "cut.tle", named[:-1])
    with pytest.raises(ValueError, match=rf"{re.escape(cut)}:6: truncated file"):
        load_tle_file(cut)

    swapped = _write(tmp_path / "swap.tle", [tles[0][1], tles[0][0]])
    with pytest.raises(ValueError, match=r"swap.tle:1: expected TLE line 1"):
        load_tle_file(swapped)

    one = _write(tmp_path / "one.tle", named[:3])
    short = load_config("paper", overrides=[f"scenario.leo.tle_file={one}"]).scenario
    with pytest.raises(ValueError, match=r"one.tle: holds 1 element sets.*count is 2"):
        scenario_tles(short)
