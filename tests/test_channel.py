"""A2G and A2S channel models (Sec. II-B) against closed forms and published values."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sagin.config import ChannelConfig
from sagin.phy import arrays, channel, fading, multipath, pathloss
from sagin.phy.scenario import ABS, GBS, LEO0
from sagin.phy.units import SPEED_OF_LIGHT_MPS

HYP = settings(derandomize=True, deadline=None, max_examples=40)

URBAN = ChannelConfig()  # a = 9.61, b = 0.16, eta_LoS = 1 dB, eta_NLoS = 20 dB (Sec. V-A)


def _fspl_friis_db(d_m: float, f_hz: float) -> float:
    """Friis in engineering units: 20 log10(d_km) + 20 log10(f_MHz) + 32.45 [dB]."""
    return 20 * math.log10(d_m / 1e3) + 20 * math.log10(f_hz / 1e6) + 32.45


def _a2g_pl_db(d_m: float, theta_deg: float, f_hz: float, ch: ChannelConfig) -> float:
    """The paper's average A2G path loss, written out in this test."""
    p = 1.0 / (1.0 + ch.los_a * math.exp(-ch.los_b * (theta_deg - ch.los_a)))
    fspl = 20 * math.log10(4 * math.pi * d_m * f_hz / SPEED_OF_LIGHT_MPS)
    return fspl + p * ch.eta_los_db + (1 - p) * ch.eta_nlos_db


# --------------------------------------------------------------------------------------
# Large scale
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("d_m", "f_hz", "expected_db"),
    [
        (1e3, 2.4e9, 100.05),  # textbook value of FSPL(1 km, 2.4 GHz)
        (550e3, 2.185e9, _fspl_friis_db(550e3, 2.185e9)),  # LEO overhead, ~154.05 dB
        (75.0, 4.7e9, _fspl_friis_db(75.0, 4.7e9)),  # UAV right above the ABS
        (100.0, 6.7e9, _fspl_friis_db(100.0, 6.7e9)),
    ],
)
def test_free_space_path_loss_published_values(d_m, f_hz, expected_db):
    got = pathloss.free_space_path_loss_db(d_m, SPEED_OF_LIGHT_MPS / f_hz)
    np.testing.assert_allclose(got, expected_db, atol=0.01)


def test_free_space_path_loss_scaling():
    """+6.02 dB per doubling of distance or of frequency (inverse-square law)."""
    lam = 0.05
    d = np.array([10.0, 20.0, 40.0])
    np.testing.assert_allclose(
        np.diff(pathloss.free_space_path_loss_db(d, lam)), 20 * math.log10(2)
    )
    np.testing.assert_allclose(
        pathloss.free_space_path_loss_db(10.0, lam / 2)
        - pathloss.free_space_path_loss_db(10.0, lam),
        20 * math.log10(2),
    )


@pytest.mark.parametrize(
    ("a", "b"),
    [(4.88, 0.43), (9.61, 0.16), (12.08, 0.11), (27.23, 0.08)],  # Al-Hourani et al. (2014)
)
def test_los_probability_shape(a, b):
    theta = np.linspace(0.0, 90.0, 901)
    p = pathloss.los_probability(theta, a, b)
    assert np.all(np.isfinite(p))
    assert np.all((p >= 0) & (p <= 1))
    # Strictly increasing; in double precision P_LoS may round to exactly 1 near 90 deg for
    # steep (suburban) curves, so require strictness wherever it is representably below 1.
    dp = np.diff(p)
    assert np.all(dp >= 0)
    below_one = p[1:] < 1 - 1e-12
    assert below_one[:450].all()  # 0..45 deg is never saturated
    assert np.all(dp[below_one] > 0), "P_LoS must increase strictly with elevation"
    np.testing.assert_allclose(pathloss.los_probability(a, a, b), 1 / (1 + a), rtol=1e-14)
    np.testing.assert_allclose(
        pathloss.los_probability(90.0, a, b), 1 / (1 + a * math.exp(-b * (90 - a))), rtol=1e-14
    )


def test_los_probability_urban_published_numbers():
    """Urban (a, b) = (9.61, 0.16): P_LoS(90 deg) = 0.999975, P_LoS(45 deg) = 0.9677 and the
    50 % point at theta = a + ln(a) / b = 23.75 deg."""
    np.testing.assert_allclose(pathloss.los_probability(90.0, 9.61, 0.16), 0.999975, atol=1e-6)
    np.testing.assert_allclose(pathloss.los_probability(45.0, 9.61, 0.16), 0.9677, atol=1e-4)
    np.testing.assert_allclose(
        pathloss.los_probability(9.61 + math.log(9.61) / 0.16, 9.61, 0.16), 0.5, atol=1e-12
    )
    # The urban curve does not saturate in double precision: strict increase all the way.
    p = pathloss.los_probability(np.linspace(0.0, 90.0, 9001), 9.61, 0.16)
    assert np.all(np.diff(p) > 0)


@pytest.mark.parametrize(
    ("rx", "tx", "expected"),
    [
        ([250.0, 250.0, 100.0], [250.0, 250.0, 25.0], 90.0),  # UAV right above the GBS
        ([250.0, 250.0, 1.5], [250.0, 250.0, 25.0], 90.0),  # Eve right below it: |dH|
        ([325.0, 250.0, 100.0], [250.0, 250.0, 25.0], 45.0),  # d_h = dH = 75 m
        ([250.0, 250.0 + 75 * math.sqrt(3), 100.0], [250.0, 250.0, 25.0], 30.0),
        ([500.0, 500.0, 25.0], [250.0, 250.0, 25.0], 0.0),  # same height
    ],
)
def test_elevation_angle(rx, tx, expected):
    theta = pathloss.elevation_angle_deg(np.array(rx), np.array(tx))
    np.testing.assert_allclose(theta, expected, atol=1e-12)
    if expected == 90.0:
        assert float(theta) == 90.0  # exactly, so P_LoS is the 90-deg value, not NaN
        assert np.isfinite(pathloss.los_probability(theta, URBAN.los_a, URBAN.los_b))


@given(
    d=st.floats(1.0, 2e3),
    theta=st.floats(0.0, 90.0),
    f=st.sampled_from([2.185e9, 4.7e9, 6.7e9]),
)
@HYP
def test_a2g_path_loss_formula_and_bounds(d, theta, f):
    lam = SPEED_OF_LIGHT_MPS / f
    pl = float(pathloss.a2g_path_loss_db(d, theta, lam, URBAN))
    np.testing.assert_allclose(pl, _a2g_pl_db(d, theta, f, URBAN), atol=1e-9)
    fspl = float(pathloss.free_space_path_loss_db(d, lam))
    assert fspl + URBAN.eta_los_db - 1e-9 <= pl <= fspl + URBAN.eta_nlos_db + 1e-9


def test_a2s_path_loss_and_large_scale_gain():
    lam = SPEED_OF_LIGHT_MPS / 2.185e9
    np.testing.assert_allclose(
        pathloss.a2s_path_loss_db(550e3, lam, 1.0), _fspl_friis_db(550e3, 2.185e9) + 1.0, atol=0.01
    )
    pl = np.array([0.0, 3.0, 10.0, 100.0, 154.05])
    np.testing.assert_allclose(pathloss.large_scale_gain(pl), 10 ** (-pl / 10), rtol=1e-14)
    np.testing.assert_allclose(pathloss.large_scale_gain(3.0), 0.5012, atol=1e-4)


# --------------------------------------------------------------------------------------
# Small scale
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("num_paths", [1, 2, 3, 5])
def test_path_power_fractions_sum_to_one(num_paths):
    ch = dataclasses.replace(URBAN, num_paths=num_paths)
    theta = np.linspace(0, 90, 19).reshape(19, 1)
    p = multipath.path_power_fractions(theta, ch)
    assert p.shape == (19, 1, num_paths)
    np.testing.assert_allclose(p.sum(-1), 1.0, rtol=1e-14)
    assert np.all(p >= 0)
    if num_paths > 1:
        np.testing.assert_allclose(p[..., 0], pathloss.los_probability(theta, ch.los_a, ch.los_b))
        np.testing.assert_allclose(p[..., 1:], p[..., 1:2] * np.ones(num_paths - 1))


@pytest.mark.parametrize("k_db", [0.0, 10.0, 20.0])
def test_rician_fading_moments(k_db):
    """E|f|^2 = 1 and E f = sqrt(K/(K+1)); tolerance = 5 standard errors of 200k samples."""
    n = 200_000
    f = fading.rician_fading(np.random.default_rng(7), (n,), k_db)
    assert f.dtype == np.complex128
    k = 10 ** (k_db / 10)
    power = np.abs(f) ** 2
    assert abs(power.mean() - 1.0) < 5 * power.std() / math.sqrt(n)
    se_mean = math.sqrt(1 / (k + 1) / n)  # each of Re, Im has variance 1 / (2 (K+1))
    assert abs(f.real.mean() - math.sqrt(k / (k + 1))) < 5 * se_mean
    assert abs(f.imag.mean()) < 5 * se_mean
    # The diffuse part has variance 1/(K+1) (|f - Ef|^2 is exponential: relative SE 1/sqrt(n)).
    np.testing.assert_allclose(np.var(f), 1 / (k + 1), rtol=5 / math.sqrt(n))


def test_draw_fast_fading_shapes(scenario, rng):
    ff = channel.draw_fast_fading(rng, scenario, 5)
    assert ff.uav.shape == (2, 5, scenario.num_uavs, 3)
    assert ff.eve.shape == (1, 1, 5, 3)  # (E, G, R, L): one Eve on one GBS
    assert ff.num_realizations == 5
    assert channel.draw_fast_fading(rng, scenario).num_realizations == 100  # N_ff (Fig. 5b)


def test_a2g_channel_single_path_single_antenna(rng):
    """L = 1, M = K = 1 with the elements at the reference points: H = sqrt(beta) alpha."""
    beta = 3.2e-9
    alpha = np.array([0.3 - 0.7j])
    u = np.array([[0.6, 0.0, 0.8]])
    a = arrays.steering_vector(u, np.zeros((1, 3)), 0.05)  # (1, 1) = [[1]]
    h = channel.a2g_channel(beta, alpha, a, a)
    assert h.shape == (1, 1)
    np.testing.assert_allclose(h[0, 0], math.sqrt(beta) * alpha[0], rtol=1e-14)


@pytest.mark.parametrize(("m", "k"), [(4, 16), (2, 3), (5, 1)])
def test_a2g_channel_single_path_is_rank_one(rng, m, k):
    beta = 1e-8
    alpha = np.array([0.8 * np.exp(0.3j)])
    lam = 0.05
    u_r = arrays.unit(rng.standard_normal((1, 3)))
    u_t = arrays.unit(rng.standard_normal((1, 3)))
    a_r = arrays.steering_vector(u_r, rng.uniform(-0.1, 0.1, (m, 3)), lam)
    a_t = arrays.steering_vector(u_t, rng.uniform(-0.1, 0.1, (k, 3)), lam)
    h = channel.a2g_channel(beta, alpha, a_r, a_t)
    s = np.linalg.svd(h, compute_uv=False)
    assert s[1:].max(initial=0.0) < 1e-12 * s[0]
    np.testing.assert_allclose(
        np.sum(np.abs(h) ** 2), beta * abs(alpha[0]) ** 2 * m * k, rtol=1e-12
    )
    # Every entry has the same magnitude sqrt(beta)|alpha| (unit-modulus steering vectors).
    np.testing.assert_allclose(np.abs(h), math.sqrt(beta) * abs(alpha[0]), rtol=1e-12)


def _nominal_ma(scenario, n: int, shift: int = 4) -> np.ndarray:
    return np.broadcast_to(scenario.ma_nominal_m + scenario.ma_shifts_m[shift], (n, 4, 2)).copy()


@pytest.mark.parametrize(
    ("bs", "xy", "shift"), [(GBS, (150.0, 300.0), 4), (ABS, (400.0, 120.0), 8)]
)
def test_direct_path_channel_matches_spherical_wave(scenario_l1, bs, xy, shift):
    """With L = 1 and unit fading, every entry of H is the free-space wave between element k of
    the BS and antenna m of the UAV: sqrt(beta) exp(-j 2 pi |x_m - t_k| / lambda). The plane-wave
    model may differ from the exact spherical phase only by the Fresnel term, bounded by
    (2 pi / lambda) max|r_m - t_k|^2 / (2 d); beta is the paper's PL written out here."""
    sc = scenario_l1
    lam = float(sc.wavelength_m[bs])
    ma = _nominal_ma(sc, 1, shift)
    h = channel.a2g_channels(sc, bs, np.array([xy]), ma, np.ones((1, 1, 1)))[0, 0]  # (M, K)
    tx = np.asarray(sc.a2g_positions_m[bs])
    rx = np.array([xy[0], xy[1], sc.uav_altitude_m])
    d = float(np.linalg.norm(rx - tx))
    theta = math.degrees(math.atan2(rx[2] - tx[2], math.hypot(*(rx[:2] - tx[:2]))))
    beta = 10 ** (-_a2g_pl_db(d, theta, SPEED_OF_LIGHT_MPS / lam, sc.config.channel) / 10)

    rx_el = rx + np.concatenate([ma[0], np.zeros((4, 1))], -1)  # (M, 3)
    tx_el = tx + sc.a2g_elements_m[bs]  # (K, 3)
    dist = np.linalg.norm(rx_el[:, None] - tx_el[None], axis=-1)  # (M, K)
    exact = np.exp(-2j * np.pi * dist / lam)

    np.testing.assert_allclose(np.abs(h), math.sqrt(beta), rtol=1e-10)
    err = np.abs(np.angle(h / (math.sqrt(beta) * exact)))
    offsets = (rx_el - rx)[:, None] - (tx_el - tx)[None]
    fresnel = 2 * np.pi / lam * np.max(np.sum(offsets**2, -1)) / (2 * d)
    assert err.max() <= fresnel + 1e-9
    assert fresnel < 0.1  # far field indeed: the plane-wave model is accurate here


def test_direct_path_channel_scales_with_fading(scenario_l1):
    """H is linear in the path's fading factor and a rigid MA shift is a common phase."""
    sc = scenario_l1
    xy = np.array([[60.0, 80.0]])
    f = np.array([[[0.4 - 1.1j]], [[1.0 + 0.0j]]])  # (R=2, n=1, L=1)
    h = channel.a2g_channels(sc, GBS, xy, _nominal_ma(sc, 1), f)
    np.testing.assert_allclose(h[0], f[0, 0, 0] * h[1], rtol=1e-12)
    h_shift = channel.a2g_channels(sc, GBS, xy, _nominal_ma(sc, 1, shift=2), f)
    delta = sc.ma_shifts_m[2] - sc.ma_shifts_m[4]
    u = np.append(xy[0], sc.uav_altitude_m) - sc.a2g_positions_m[GBS]
    u /= np.linalg.norm(u)
    phase = np.exp(-2j * np.pi / sc.wavelength_m[GBS] * (u[:2] @ delta))
    np.testing.assert_allclose(h_shift, phase * h, rtol=1e-10)


def test_eve_channel_single_path_magnitude(scenario_l1):
    """Eve 1.5 m high, GBS 25 m: her beta uses |dH| = 23.5 m; |g_e,k| = sqrt(beta_e) |f|."""
    sc = scenario_l1
    f = np.array([[0.9 + 0.2j]])
    g = channel.eve_channel(sc, f)
    assert g.shape == (1, 16)
    d_vec = sc.eve_position_m - sc.a2g_positions_m[GBS]
    d = float(np.linalg.norm(d_vec))
    theta = math.degrees(math.atan2(23.5, math.hypot(d_vec[0], d_vec[1])))
    beta = 10 ** (-_a2g_pl_db(d, theta, sc.config.gbs.carrier_hz, sc.config.channel) / 10)
    np.testing.assert_allclose(np.abs(g[0]), math.sqrt(beta) * abs(f[0, 0]), rtol=1e-10)


@pytest.mark.parametrize("bs", [LEO0, LEO0 + 1])
@pytest.mark.parametrize("slot", [0, 17, 40])
def test_a2s_channel_rank_one_with_free_space_norm(scenario, bs, slot):
    """H^A2S = sqrt(beta) e^{-j2pi d/lambda} a_u a_s^H: rank 1, ||H||_F^2 = beta K_u K_s with
    beta = 10^(-(20 log10(4 pi d / lambda) + eta_LoS) / 10) computed here."""
    xy = np.array([[25.0, 25.0], [250.0, 480.0], [475.0, 100.0]])
    h = channel.a2s_channels(scenario, bs, slot, xy)
    assert h.shape == (1, 3, 64, 64) and h.dtype == np.complex128
    sat = scenario.sat_positions_m[bs - LEO0, slot]
    lam = SPEED_OF_LIGHT_MPS / scenario.config.leo.carrier_hz
    for u in range(3):
        d = float(np.linalg.norm(np.append(xy[u], scenario.uav_altitude_m) - sat))
        assert 5.4e5 < d < 3.5e6
        pl = 20 * math.log10(4 * math.pi * d / lam) + scenario.config.channel.eta_los_db
        beta = 10 ** (-pl / 10)
        s = np.linalg.svd(h[0, u], compute_uv=False)
        assert s[1] < 1e-10 * s[0]
        np.testing.assert_allclose(np.sum(np.abs(h[0, u]) ** 2), beta * 64 * 64, rtol=1e-10)
        np.testing.assert_allclose(s[0] ** 2, beta * 64 * 64, rtol=1e-10)


def test_a2s_channel_closed_form_for_overhead_satellite():
    """Satellite straight above a UAV, ULA and UPA horizontal: u = -z is broadside to both, so
    a_u = a_s = 1 and H = sqrt(beta) e^{-j 2 pi d / lambda} * ones."""
    lam = 0.137
    d = 550e3
    sat_el = arrays.nadir_upa_positions_m((8, 8), lam / 2, [0.0, 0.0, -1.0])
    ula = arrays.ula_positions_m(4, lam / 2)
    h = channel.a2s_channel([0.0, 0.0, d + 100.0], sat_el, [[0.0, 0.0, 100.0]], ula, lam, 1.0)
    beta = 10 ** (-(20 * math.log10(4 * math.pi * d / lam) + 1.0) / 10)
    np.testing.assert_allclose(
        h[0], math.sqrt(beta) * np.exp(-2j * np.pi * d / lam) * np.ones((4, 64)), rtol=1e-9
    )


# --------------------------------------------------------------------------------------
# Scenario-level channels: shapes and finiteness at every valid position
# --------------------------------------------------------------------------------------


def test_scenario_channel_shapes_and_dtypes(scenario, rng):
    n, r = 3, 5
    xy = np.array([[30.0, 40.0], [250.0, 250.0], [480.0, 20.0]])
    f = fading.rician_fading(rng, (r, n, 3), 10.0)
    for bs in (GBS, ABS):
        h = channel.a2g_channels(scenario, bs, xy, _nominal_ma(scenario, n), f)
        assert h.shape == (r, n, 4, 16) and h.dtype == np.complex128
    g = channel.eve_channel(scenario, f[:, 0])
    assert g.shape == (r, 16) and g.dtype == np.complex128
    s = channel.a2s_channels(scenario, LEO0, 0, xy)
    assert s.shape == (1, n, 64, 64) and s.dtype == np.complex128


def test_scenario_channel_argument_checks(scenario):
    xy = np.array([[30.0, 40.0]])
    with pytest.raises(ValueError, match="A2G"):
        channel.a2g_channels(scenario, LEO0, xy, _nominal_ma(scenario, 1), np.ones((1, 1, 3)))
    with pytest.raises(ValueError, match="satellite"):
        channel.a2s_channels(scenario, ABS, 0, xy)
    with pytest.raises(ValueError, match="satellite"):
        channel.a2s_channels(scenario, scenario.num_bs, 0, xy)
    with pytest.raises(ValueError, match="slot"):
        channel.a2s_channels(scenario, LEO0, scenario.config.mission.num_slots + 1, xy)


SPECIAL_XY = [
    (250.0, 250.0),  # right above the GBS
    (100.0, 400.0),  # right above the ABS
    (300.0, 300.0),  # right above Eve
    (0.0, 0.0),
    (0.0, 500.0),
    (500.0, 0.0),
    (500.0, 500.0),
]
xy_points = st.one_of(
    st.sampled_from(SPECIAL_XY),
    st.tuples(st.floats(0.0, 500.0), st.floats(0.0, 500.0)),
)


@given(
    points=st.lists(xy_points, min_size=1, max_size=4),
    shift=st.integers(0, 8),
    seed=st.integers(0, 2**16),
)
@HYP
def test_a2g_channels_finite_everywhere(scenario, points, shift, seed):
    xy = np.array(points, dtype=float)
    n = len(points)
    f = fading.rician_fading(np.random.default_rng(seed), (2, n, 3), 10.0)
    for bs in (GBS, ABS):
        h = channel.a2g_channels(scenario, bs, xy, _nominal_ma(scenario, n, shift), f)
        assert np.all(np.isfinite(h))
        # Frobenius power bounded by beta * (sum_l sqrt(p_l)|f_l|)^2 * M K (triangle inequality)
        rx = scenario.uav_positions_3d(xy)
        geo = multipath.a2g_path_geometry(
            rx, scenario.a2g_positions_m[bs], scenario.scatterers_m[bs]
        )
        lam = float(scenario.wavelength_m[bs])
        beta = np.array(
            [
                10 ** (-_a2g_pl_db(d, t, SPEED_OF_LIGHT_MPS / lam, scenario.config.channel) / 10)
                for d, t in zip(geo.distance_m, geo.elevation_deg, strict=True)
            ]
        )
        p_l = multipath.path_power_fractions(geo.elevation_deg, scenario.config.channel)
        amp = np.sum(np.sqrt(p_l) * np.abs(f), -1)
        bound = beta * amp**2 * 4 * 16
        assert np.all(np.sum(np.abs(h) ** 2, axis=(-1, -2)) <= bound * (1 + 1e-9))


eve_points = st.one_of(
    st.sampled_from(
        [
            (250.0, 250.0, 1.5),
            (250.0, 250.0, 0.0),
            (250.0, 250.0, 60.0),
            (0.0, 0.0, 0.0),
            (500.0, 500.0, 0.0),
            (250.0, 251.0, 25.0),
        ]
    ),
    st.tuples(st.floats(0.0, 500.0), st.floats(0.0, 500.0), st.floats(0.0, 24.0)),
)


@given(pos=eve_points, seed=st.integers(0, 2**16))
@HYP
def test_eve_channel_finite_everywhere(scenario, pos, seed):
    sc = dataclasses.replace(scenario, eve_positions_m=np.array([pos]))
    f = fading.rician_fading(np.random.default_rng(seed), (3, 3), 10.0)
    g = channel.eve_channel(sc, f)
    assert g.shape == (3, 16)
    assert np.all(np.isfinite(g))


@given(
    points=st.lists(xy_points, min_size=1, max_size=3),
    slot=st.integers(0, 40),
    bs=st.sampled_from([LEO0, LEO0 + 1]),
)
@HYP
def test_a2s_channels_finite_everywhere(scenario, points, slot, bs):
    h = channel.a2s_channels(scenario, bs, slot, np.array(points, dtype=float))
    assert np.all(np.isfinite(h))
    assert np.all(np.abs(h) > 0)
