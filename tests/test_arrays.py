"""Array geometries and steering vectors (Sec. II-B) against closed forms.

Convention (module docstring of ``sagin.phy.arrays`` and the paper's a_t, a_r): a plane wave
propagating along the unit vector u has, at element position t, the phase
exp(-j 2 pi / lambda u^T t) relative to the array reference point.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sagin.config import MAConfig
from sagin.phy import arrays
from sagin.phy.units import SPEED_OF_LIGHT_MPS

HYP = settings(derandomize=True, deadline=None, max_examples=50)

# Unit directions from spherical angles (azimuth, elevation), both ends included.
azimuths = st.floats(-math.pi, math.pi, allow_nan=False)
elevations = st.floats(-math.pi / 2, math.pi / 2, allow_nan=False)


def _direction(az: float, el: float) -> np.ndarray:
    return np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])


def _random_directions(rng: np.random.Generator, n: int) -> np.ndarray:
    v = rng.standard_normal((n, 3))
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


# --------------------------------------------------------------------------------------
# Steering vectors
# --------------------------------------------------------------------------------------


def test_ma_on_nominal_grid_equals_fixed_upa_and_closed_form(scenario, rng):
    """Uniformly placed MAs are a fixed 2x2 UPA: same response, and the textbook formula.

    For half-wavelength spacing and element (i, j) at ((j - 1/2) lambda/2, (i - 1/2) lambda/2)
    (rows along y, columns along x, centred), the phase is -pi (u_x (j - 1/2) + u_y (i - 1/2)).
    """
    lam = scenario.ma_wavelength_m
    ma = scenario.config.ma
    assert ma.nominal_shape == (2, 2) and ma.nominal_spacing_wavelengths == 0.5
    nominal = arrays.nominal_ma_positions_m(ma, lam)  # (4, 2)
    u = _random_directions(rng, 64)  # (64, 3)

    a_ma = arrays.ma_steering_vector(u, nominal, lam)
    fixed = np.concatenate([nominal, np.zeros((4, 1))], axis=-1)  # the same UPA, z = 0
    a_fixed = arrays.steering_vector(u, fixed, lam)
    np.testing.assert_allclose(a_ma, a_fixed, rtol=0, atol=1e-13)

    expected = np.empty((64, 4), dtype=complex)
    for i, j in itertools.product(range(2), range(2)):
        ci, cj = i - 0.5, j - 0.5  # centred indices
        expected[:, i * 2 + j] = np.exp(-1j * np.pi * (u[:, 0] * cj + u[:, 1] * ci))
    np.testing.assert_allclose(a_ma, expected, rtol=0, atol=1e-12)
    # Relative to element 0 this is the usual exp(-j pi (u_x j + u_y i)) with integer i, j.
    rel = a_ma / a_ma[:, :1]
    for i, j in itertools.product(range(2), range(2)):
        np.testing.assert_allclose(
            rel[:, i * 2 + j], np.exp(-1j * np.pi * (u[:, 0] * j + u[:, 1] * i)), atol=1e-12
        )


def test_ma_steering_ignores_vertical_component(scenario, rng):
    """The MA panel is horizontal (r_bar = [x, y, 0]): u_z does not change a_r."""
    lam = scenario.ma_wavelength_m
    pos = rng.uniform(-0.2, 0.2, size=(4, 2))
    u = _random_directions(rng, 16)
    flipped = u * np.array([1.0, 1.0, -1.0])
    np.testing.assert_allclose(
        arrays.ma_steering_vector(u, pos, lam),
        arrays.ma_steering_vector(flipped, pos, lam),
        atol=1e-13,
    )


@given(az=azimuths, el=elevations, n=st.integers(1, 70), lam=st.floats(0.01, 1.0))
@HYP
def test_steering_vector_unit_modulus_and_norm(az, el, n, lam):
    """|a_k| = 1 for every element and ||a||^2 = number of elements."""
    pos = np.random.default_rng(n).uniform(-2.0, 2.0, size=(n, 3))
    a = arrays.steering_vector(_direction(az, el), pos, lam)
    assert a.shape == (n,) and a.dtype == np.complex128
    np.testing.assert_allclose(np.abs(a), 1.0, rtol=1e-12)
    np.testing.assert_allclose(np.vdot(a, a).real, n, rtol=1e-12)


@given(
    az=azimuths,
    el=elevations,
    dx=st.floats(-0.3, 0.3),
    dy=st.floats(-0.3, 0.3),
)
@HYP
def test_rigid_body_shift_is_a_common_phase(scenario, az, el, dx, dy):
    """a_r(R + Delta) = exp(-j 2 pi / lambda u_h . Delta) a_r(R): a rigid shift only rotates
    the whole response by one scalar phase."""
    lam = scenario.ma_wavelength_m
    u = _direction(az, el)
    shift = np.array([dx, dy])
    base = scenario.ma_nominal_m
    a0 = arrays.ma_steering_vector(u, base, lam)
    a1 = arrays.ma_steering_vector(u, base + shift, lam)
    phase = np.exp(-2j * np.pi / lam * (u[0] * dx + u[1] * dy))
    np.testing.assert_allclose(a1, phase * a0, rtol=0, atol=1e-11)


def test_steering_vector_broadcasts_over_batches(rng):
    """(..., 3) directions against (..., K, 3) positions give (..., K), element by element."""
    u = _random_directions(rng, 6).reshape(2, 3, 3)
    pos = rng.uniform(-1, 1, size=(3, 5, 3))  # broadcast against the (2, 3) batch
    a = arrays.steering_vector(u, pos, 0.1)
    assert a.shape == (2, 3, 5)
    b, c, k = 1, 2, 4
    np.testing.assert_allclose(
        a[b, c, k], np.exp(-2j * np.pi / 0.1 * u[b, c] @ pos[c, k]), rtol=1e-12
    )


# --------------------------------------------------------------------------------------
# Movable-antenna region, rigid-body shifts and the per-antenna grid
# --------------------------------------------------------------------------------------


def test_ma_reference_wavelength_is_the_longest_a2g_wavelength(scenario):
    """reference: longest_a2g -> lambda_ref = c / 4.7 GHz (the ABS carrier) = 63.79 mm."""
    np.testing.assert_allclose(scenario.ma_wavelength_m, SPEED_OF_LIGHT_MPS / 4.7e9, rtol=1e-12)
    np.testing.assert_allclose(scenario.ma_wavelength_m, 0.0637856, rtol=1e-6)
    np.testing.assert_allclose(scenario.ma_region_half_width_m, 4 * scenario.ma_wavelength_m)
    np.testing.assert_allclose(scenario.ma_min_spacing_m, 0.5 * scenario.ma_wavelength_m)


def test_nominal_ma_layout(scenario):
    """Nominal 2x2 layout: centred, half-wavelength nearest-neighbour spacing (>= d~_min)."""
    lam = scenario.ma_wavelength_m
    r = scenario.ma_nominal_m
    assert r.shape == (4, 2)
    np.testing.assert_allclose(r.mean(axis=0), 0.0, atol=1e-15)
    d = np.linalg.norm(r[:, None] - r[None], axis=-1)
    off = d[~np.eye(4, dtype=bool)]
    np.testing.assert_allclose(off.min(), lam / 2, rtol=1e-12)
    np.testing.assert_allclose(off.max(), math.sqrt(2) * lam / 2, rtol=1e-12)
    assert off.min() >= scenario.ma_min_spacing_m * (1 - 1e-12)


@pytest.mark.parametrize("num_shifts", [1, 4, 9, 16, 25])
def test_rigid_body_shift_grid(num_shifts):
    """N_sh shifts on a sqrt(N_sh) x sqrt(N_sh) grid over [-S, S]^2; zero is one of them for odd
    sqrt(N_sh); every shifted nominal array stays inside [-D, D]^2."""
    lam = 0.06
    k = math.isqrt(num_shifts)
    ma = MAConfig(num_shifts=num_shifts)
    shifts = arrays.rigid_body_shifts_m(ma, lam)
    assert shifts.shape == (num_shifts, 2)
    assert len({tuple(np.round(s, 12)) for s in shifts}) == num_shifts  # all distinct
    has_zero = bool(np.any(np.all(np.abs(shifts) < 1e-15, axis=-1)))
    assert has_zero == (k % 2 == 1)
    if k > 1:
        np.testing.assert_allclose(np.abs(shifts).max(), ma.max_shift_wavelengths * lam)
    d = ma.region_half_width_wavelengths * lam
    moved = arrays.nominal_ma_positions_m(ma, lam)[None] + shifts[:, None]
    assert np.all(np.abs(moved) <= d * (1 + 1e-12))


def test_default_shifts_touch_but_do_not_leave_the_region(scenario):
    """Default config: 9 shifts incl. zero; the outer ones put an antenna on the edge x = +-D."""
    d = scenario.ma_region_half_width_m
    shifts = scenario.ma_shifts_m
    assert shifts.shape == (9, 2)
    np.testing.assert_array_equal(shifts[4], [0.0, 0.0])  # middle of the 3x3 grid
    moved = scenario.ma_nominal_m[None] + shifts[:, None]  # (9, 4, 2)
    assert np.all(np.abs(moved) <= d * (1 + 1e-12))
    np.testing.assert_allclose(np.abs(moved).max(), d, rtol=1e-12)
    # A rigid shift keeps the pairwise spacing (the d~_min constraint of eq. problem_c7).
    for m in moved:
        dist = np.linalg.norm(m[:, None] - m[None], axis=-1)[~np.eye(4, dtype=bool)]
        assert dist.min() >= scenario.ma_min_spacing_m * (1 - 1e-12)


def test_per_antenna_grid_has_49_points_spanning_the_region(scenario):
    d = scenario.ma_region_half_width_m
    g = scenario.ma_grid_m
    assert g.shape == (49, 2)
    for axis in (0, 1):
        vals = np.unique(np.round(g[:, axis] / d, 12))
        np.testing.assert_allclose(vals, np.linspace(-1, 1, 7), atol=1e-12)
    np.testing.assert_allclose(g.min(axis=0), [-d, -d])
    np.testing.assert_allclose(g.max(axis=0), [d, d])
    # Point g at row g // 7 (y), column g % 7 (x) (the documented indexing).
    np.testing.assert_allclose(g[8], [-d + 2 * d / 6, -d + 2 * d / 6])
    np.testing.assert_allclose(g[1], [-d + 2 * d / 6, -d])


# --------------------------------------------------------------------------------------
# BS, satellite and UAV arrays
# --------------------------------------------------------------------------------------


def _grid_spacings(pos: np.ndarray, shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    g = pos.reshape(shape[0], shape[1], 3)
    along_rows = np.linalg.norm(np.diff(g, axis=0), axis=-1)
    along_cols = np.linalg.norm(np.diff(g, axis=1), axis=-1)
    return along_rows, along_cols


@pytest.mark.parametrize("bs_name", ["gbs", "abs"])
def test_bs_upa_geometry_from_config(scenario, bs_name):
    """Configured GBS/ABS UPA: lambda/2 spacing; every element in the plane normal to the
    boresight n = (cos t cos az, cos t sin az, sin t); columns horizontal."""
    bs = getattr(scenario.config, bs_name)
    b = 0 if bs_name == "gbs" else 1
    lam = SPEED_OF_LIGHT_MPS / bs.carrier_hz
    pos = scenario.a2g_elements_m[b]
    assert pos.shape == (16, 3)
    rows, cols = _grid_spacings(pos, bs.array_shape)
    np.testing.assert_allclose(rows, lam / 2, rtol=1e-12)
    np.testing.assert_allclose(cols, lam / 2, rtol=1e-12)
    az, t = math.radians(bs.boresight_azimuth_deg), math.radians(bs.tilt_deg)
    normal = np.array([math.cos(t) * math.cos(az), math.cos(t) * math.sin(az), math.sin(t)])
    np.testing.assert_allclose(pos @ normal, 0.0, atol=1e-15)
    g = pos.reshape(4, 4, 3)
    np.testing.assert_allclose(np.diff(g, axis=1)[..., 2], 0.0, atol=1e-15)  # columns horizontal
    np.testing.assert_allclose(pos.mean(axis=0), 0.0, atol=1e-15)  # centred on the reference


@given(
    rows=st.integers(1, 6),
    cols=st.integers(1, 6),
    spacing=st.floats(1e-3, 1.0),
    az=azimuths,
    tilt=st.floats(-math.pi / 2, math.pi / 2),
)
@HYP
def test_tilted_upa_positions(rows, cols, spacing, az, tilt):
    pos = arrays.tilted_upa_positions_m((rows, cols), spacing, az, tilt)
    assert pos.shape == (rows * cols, 3)
    along_rows, along_cols = _grid_spacings(pos, (rows, cols))
    np.testing.assert_allclose(along_rows, spacing, rtol=1e-12)
    np.testing.assert_allclose(along_cols, spacing, rtol=1e-12)
    normal = _direction(az, tilt)
    np.testing.assert_allclose(pos @ normal, 0.0, atol=1e-12 * max(spacing * (rows + cols), 1))
    # The panel is a genuine 2-D grid: row and column axes are orthogonal.
    g = pos.reshape(rows, cols, 3)
    if rows > 1 and cols > 1:
        np.testing.assert_allclose(np.dot(g[1, 0] - g[0, 0], g[0, 1] - g[0, 0]), 0.0, atol=1e-15)


@given(az=azimuths, el=elevations, spacing=st.floats(1e-3, 1.0))
@HYP
def test_nadir_upa_perpendicular_to_nadir(az, el, spacing):
    """Nadir UPA elements lie in the plane perpendicular to the nadir vector, lambda/2 apart."""
    nadir = _direction(az, el)
    pos = arrays.nadir_upa_positions_m((8, 8), spacing, nadir)
    assert pos.shape == (64, 3)
    np.testing.assert_allclose(pos @ nadir, 0.0, atol=1e-12 * spacing * 10)
    along_rows, along_cols = _grid_spacings(pos, (8, 8))
    np.testing.assert_allclose(along_rows, spacing, rtol=1e-10)
    np.testing.assert_allclose(along_cols, spacing, rtol=1e-10)


@pytest.mark.parametrize(
    "nadir", [[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]
)
def test_nadir_upa_special_directions(nadir):
    """Nadir parallel to east (the fallback branch), straight down, north: still perpendicular."""
    pos = arrays.nadir_upa_positions_m((8, 8), 0.07, nadir)
    assert np.all(np.isfinite(pos))
    np.testing.assert_allclose(pos @ np.asarray(nadir), 0.0, atol=1e-15)
    np.testing.assert_allclose(np.linalg.norm(pos[1] - pos[0]), 0.07, rtol=1e-12)


def test_nadir_upa_batched_and_straight_down_is_horizontal():
    """Batch (2, 3) nadirs -> (2, 3, K, 3); straight down gives a horizontal panel (z = 0)."""
    rng = np.random.default_rng(1)
    nadir = _random_directions(rng, 6).reshape(2, 3, 3)
    nadir[0, 0] = [0.0, 0.0, -1.0]
    pos = arrays.nadir_upa_positions_m((8, 8), 0.05, nadir)
    assert pos.shape == (2, 3, 64, 3)
    np.testing.assert_allclose(np.einsum("abkc,abc->abk", pos, nadir), 0.0, atol=1e-15)
    np.testing.assert_allclose(pos[0, 0, :, 2], 0.0, atol=1e-15)


def test_scenario_satellite_arrays_point_at_the_earth_centre(scenario):
    """Every slot's satellite UPA lies in the plane perpendicular to the satellite -> Earth-
    centre line; the Earth centre in ENU is about R_E = 6371 km below the origin."""
    from sagin.phy.ephemeris import ecef_to_enu_m

    a = scenario.config.area
    centre = ecef_to_enu_m(np.zeros(3), a.latitude_deg, a.longitude_deg, a.altitude_m)
    assert 6.35e6 < -centre[2] < 6.39e6 and abs(centre[0]) < 1.0  # geodetic up, ~WGS84 radius
    nadir = centre - scenario.sat_positions_m
    nadir /= np.linalg.norm(nadir, axis=-1, keepdims=True)
    dots = np.einsum("snkc,snc->snk", scenario.sat_elements_m, nadir)
    np.testing.assert_allclose(dots, 0.0, atol=1e-12)
    lam = SPEED_OF_LIGHT_MPS / scenario.config.leo.carrier_hz
    el = scenario.sat_elements_m
    np.testing.assert_allclose(np.linalg.norm(el[:, :, 1] - el[:, :, 0], axis=-1), lam / 2)


def test_uav_upper_ula(scenario):
    """K_u = 64 elements, lambda_LEO / 2 apart on a straight centred line."""
    lam = SPEED_OF_LIGHT_MPS / scenario.config.leo.carrier_hz
    p = scenario.uav_ula_m
    assert p.shape == (64, 3)
    np.testing.assert_allclose(np.linalg.norm(np.diff(p, axis=0), axis=-1), lam / 2, rtol=1e-12)
    np.testing.assert_allclose(p.mean(axis=0), 0.0, atol=1e-15)
    # Collinear: every difference is parallel to the first one.
    d = np.diff(p, axis=0)
    np.testing.assert_allclose(np.linalg.norm(np.cross(d, d[0]), axis=-1), 0.0, atol=1e-15)


def test_unit_rejects_zero_vectors():
    with pytest.raises(ValueError, match="zero-length"):
        arrays.unit([0.0, 0.0, 0.0])
    np.testing.assert_allclose(arrays.unit([3.0, 4.0, 0.0]), [0.6, 0.8, 0.0])


def test_ma_steering_vector_is_the_3d_steering_vector_of_the_panel(rng):
    """The 2-D shortcut equals a(u) of the positions lifted to [x, y, 0], with broadcasting."""
    u = rng.standard_normal((5, 1, 3, 3))
    u /= np.linalg.norm(u, axis=-1, keepdims=True)
    r = rng.uniform(-0.1, 0.1, (5, 9, 1, 4, 2))
    got = arrays.ma_steering_vector(u, r, 0.045)
    ref = arrays.steering_vector(u, arrays.ma_positions_3d(r), 0.045)
    assert got.shape == ref.shape == (5, 9, 3, 4)
    np.testing.assert_allclose(got, ref, rtol=1e-13, atol=1e-13)
