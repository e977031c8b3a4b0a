"""Link layer (Sec. II-C): precoding, combining, SINR, Eve, secrecy rate, against closed forms."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sagin.ckm.csi import PerfectCSI
from sagin.config import LinkConfig, load_config
from sagin.phy import beamforming, channel, fading, link, lowrank, secrecy
from sagin.phy.scenario import ABS, GBS, LEO0, build_scenario
from sagin.phy.units import SPEED_OF_LIGHT_MPS

HYP = settings(derandomize=True, deadline=None, max_examples=60)


def _cn(rng: np.random.Generator, *shape: int) -> np.ndarray:
    """i.i.d. CN(0, 1) entries."""
    return (rng.standard_normal(shape) + 1j * rng.standard_normal(shape)) / math.sqrt(2)


def _unit_rows(rng: np.random.Generator, *shape: int) -> np.ndarray:
    v = _cn(rng, *shape)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _ma(scenario, n: int, shift: int = 4) -> np.ndarray:
    return np.broadcast_to(scenario.ma_nominal_m + scenario.ma_shifts_m[shift], (n, 4, 2)).copy()


# --------------------------------------------------------------------------------------
# SVD step, precoding
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize(("m", "k"), [(1, 16), (4, 16), (4, 4), (6, 2)])
def test_dominant_left_singular_vector(rng, m, k):
    """||v0|| = 1 and ||v0^H H|| = sigma_max(H) (np.linalg.svd), on both code branches."""
    h = _cn(rng, 5, m, k)
    v0 = beamforming.dominant_left_singular_vectors(h)
    assert v0.shape == (5, m)
    np.testing.assert_allclose(np.linalg.norm(v0, axis=-1), 1.0, rtol=1e-12)
    s_max = np.linalg.svd(h, compute_uv=False)[..., 0]
    np.testing.assert_allclose(
        np.linalg.norm(beamforming.effective_channels(h, v0), axis=-1), s_max, rtol=1e-10
    )


@pytest.mark.parametrize("reg", ["mmse", "zf"])
def test_single_user_rzf_is_mrt(rng, reg):
    """One user: W = h^H (h h^H + alpha)^-1 normalized is exactly h^H / ||h|| (MRT)."""
    h = _cn(rng, 4, 1, 16) * 1e-5  # realistic magnitudes: alpha = sigma^2/P is not negligible
    w = beamforming.rzf_precoders(h, 2e-14, 40.0, reg)
    assert w.shape == (4, 16, 1)
    expected = np.conj(np.swapaxes(h, -1, -2)) / np.linalg.norm(h, axis=-1, keepdims=True)
    np.testing.assert_allclose(w, expected, rtol=1e-12)


def test_rzf_rejects_unknown_regularization(rng):
    with pytest.raises(ValueError, match="regularization"):
        beamforming.rzf_precoders(_cn(rng, 1, 4), 1.0, 1.0, "mrt")


@pytest.mark.parametrize("combining", ["mmse", "svd"])
@pytest.mark.parametrize("reg", ["mmse", "zf"])
@pytest.mark.parametrize("m", [1, 4])
def test_single_user_sinr_is_snr_with_full_array_gain(rng, combining, reg, m):
    """Alone on a BS: SINR = P sigma_max(H)^2 / sigma^2 (= P ||h||^2 / sigma^2 for M = 1)."""
    p_w, noise = 40.0, 2e-14
    h = _cn(rng, 6, 1, m, 16) * 3e-5
    res = link.serve_users(h, p_w, noise, LinkConfig(combining=combining, rzf_regularization=reg))
    assert res.sinr.shape == (6, 1) and res.eve_sinr is None
    s_max = np.linalg.svd(h[:, 0], compute_uv=False)[:, 0]
    np.testing.assert_allclose(res.sinr[:, 0], p_w * s_max**2 / noise, rtol=1e-9)
    if m == 1:
        np.testing.assert_allclose(
            res.sinr[:, 0], p_w * np.sum(np.abs(h[:, 0, 0]) ** 2, -1) / noise, rtol=1e-9
        )
    np.testing.assert_allclose(res.rate, np.log2(1 + res.sinr), rtol=1e-12)


@pytest.mark.parametrize(("n", "m", "k"), [(3, 2, 8), (4, 4, 16), (2, 1, 2)])
def test_zero_forcing_nulls_interference(rng, n, m, k):
    """ZF over the effective channels (n <= K): v_u^H H_u w_k = 0 for k != u, so the SINR with
    v0 is interference-free, P_u |h_u w_u|^2 / sigma^2 with |h_u w_u|^2 = 1 / [(Heff Heff^H)^-1]_uu
    (the closed form of a unit-norm ZF column)."""
    h = _cn(rng, 3, n, m, k)
    v0 = beamforming.dominant_left_singular_vectors(h)
    heff = beamforming.effective_channels(h, v0)  # (3, n, K)
    w = beamforming.rzf_precoders(heff, 1e-3, 1.0, "zf")
    t = beamforming.beamformed_channels(h, w)  # (3, n, M, n)
    cross = np.abs(np.einsum("rum,rumk->ruk", np.conj(v0), t))  # |v_u^H H_u w_k|
    off = ~np.eye(n, dtype=bool)
    assert cross[:, off].max() < 1e-10 * cross.max()
    power = np.full(n, 1.0 / n)
    noise = 1e-3
    sinr = beamforming.received_sinr(t, v0, power, noise)
    gain = 1.0 / np.real(
        np.diagonal(np.linalg.inv(heff @ np.conj(heff.swapaxes(-1, -2))), axis1=-2, axis2=-1)
    )
    np.testing.assert_allclose(sinr, power * gain / noise, rtol=1e-8)


@pytest.mark.parametrize(("n", "k"), [(4, 2), (3, 8)])
def test_zero_forcing_on_dependent_rows_is_the_pseudo_inverse(rng, n, k):
    """A singular ZF Gram (4 UAVs on 2 antennas; 3 UAVs of which two have the same effective
    channel) has no interference-nulling precoder: the precoders are the unit-norm columns of
    ``Heff^+``, the limit of RZF as alpha -> 0, and finite."""
    heff = _cn(rng, 2, n, k)
    heff[:, 1] = heff[:, 0] * (0.5 - 0.25j)  # two UAVs along one direction
    w = beamforming.rzf_precoders(heff, 1e-3, 1.0, "zf")
    pinv = np.linalg.pinv(heff)
    np.testing.assert_allclose(w, pinv / np.linalg.norm(pinv, axis=-2, keepdims=True), atol=1e-9)


def test_zero_forcing_serves_the_whole_swarm_on_one_satellite():
    """The worst geometry for ZF: every UAV of the quick profile on the first satellite for the
    whole mission (single-path channels from one far satellite, nearly parallel). The mission
    runs and every rate is finite and non-negative."""
    from sagin.env.swarm import EnvOptions, SwarmEnv

    cfg = load_config(
        "quick",
        overrides=["scenario.link.rzf_regularization=zf", "scenario.channel.num_realizations=2"],
    )
    env = SwarmEnv(cfg, EnvOptions(csi="perfect"))
    env.reset(seed=0)
    k = int(env.layout.nvec[0])
    rates = []
    for _ in range(env.num_slots):
        a = np.zeros((env.num_agents, 3), np.int64)
        a[:, 0] = env.action_masks()[:, :k].argmax(axis=1)  # the first allowed heading
        a[:, 1] = env.scenario.first_satellite
        a[:, 2] = env.nominal_shift
        *_, info = env.step(a)
        assert info["link_shares"][env.scenario.names[env.scenario.first_satellite]] == 1.0
        rates.append(info["secrecy_rate_bps_hz"])
    assert np.all(np.isfinite(rates)) and np.min(rates) >= 0.0
    assert np.isfinite(info["episode"]["see_swarm_bpj"])


def test_received_sinr_by_hand_two_users():
    """Eq. (received_sinr) for n = 2, M = 1 written out term by term."""
    t = np.array([[[1.0 + 1.0j, 0.5j]], [[0.2, -2.0]]])  # T[u, 0, k] = h_u w_k, (2, 1, 2)
    v = np.ones((2, 1), dtype=complex)
    p = np.array([2.0, 3.0])
    noise = 0.1
    sinr = beamforming.received_sinr(t, v, p, noise)
    g1 = 2.0 * 2.0 / (3.0 * 0.25 + noise)
    g2 = 3.0 * 4.0 / (2.0 * 0.04 + noise)
    np.testing.assert_allclose(sinr, [g1, g2], rtol=1e-14)


# --------------------------------------------------------------------------------------
# MMSE combining
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("n", "m", "k", "reg"),
    [(3, 4, 16, "mmse"), (4, 2, 3, "mmse"), (3, 4, 4, "zf"), (1, 4, 16, "mmse")],
)
def test_mmse_sinr_closed_form_equals_explicit_combiner(rng, n, m, k, reg):
    """gamma_u = P_u g_u^H Q_u^-1 g_u: the n x n closed form (mmse_sinr), the explicit M x M
    combiner (mmse_combiners + received_sinr) and a direct solve here agree."""
    h = _cn(rng, 5, n, m, k)
    p = rng.uniform(0.5, 2.0, n)
    noise = 0.3
    v0 = beamforming.dominant_left_singular_vectors(h)
    w = beamforming.rzf_precoders(beamforming.effective_channels(h, v0), noise, p.sum(), reg)
    t = beamforming.beamformed_channels(h, w)
    closed = beamforming.mmse_sinr(t, p, noise)
    v = beamforming.mmse_combiners(t, p, noise)
    np.testing.assert_allclose(np.linalg.norm(v, axis=-1), 1.0, rtol=1e-12)
    explicit = beamforming.received_sinr(t, v, p, noise)
    np.testing.assert_allclose(closed, explicit, rtol=1e-9)
    direct = np.empty((5, n))
    for r in range(5):
        for u in range(n):
            g = t[r, u]  # (M, n): column k is H_u w_k
            q = noise * np.eye(m) + sum(
                p[j] * np.outer(g[:, j], np.conj(g[:, j])) for j in range(n) if j != u
            )
            direct[r, u] = p[u] * np.real(np.conj(g[:, u]) @ np.linalg.solve(q, g[:, u]))
    np.testing.assert_allclose(closed, direct, rtol=1e-9)


def test_mmse_combiner_maximizes_sinr(rng):
    """Max-SINR property: no unit-norm combiner (random ones, the SVD one) beats MMSE."""
    n, m, k = 3, 4, 5
    h = _cn(rng, 2, n, m, k)
    p = np.array([1.0, 0.5, 2.0])
    noise = 0.05
    v0 = beamforming.dominant_left_singular_vectors(h)
    w = beamforming.rzf_precoders(beamforming.effective_channels(h, v0), noise, p.sum())
    t = beamforming.beamformed_channels(h, w)
    best = beamforming.mmse_sinr(t, p, noise)
    others = [beamforming.received_sinr(t, v0, p, noise)]
    for _ in range(500):
        others.append(beamforming.received_sinr(t, _unit_rows(rng, 2, n, m), p, noise))
    others = np.stack(others)
    assert np.all(others <= best * (1 + 1e-10))
    assert np.all(others.max(axis=0) > 0.5 * best)  # and the bound is not vacuous


# --------------------------------------------------------------------------------------
# Eve and the secrecy rate
# --------------------------------------------------------------------------------------


def test_eve_sinr_by_hand_two_users():
    g = np.array([1.0 + 0.0j, 1.0j, -0.5])
    w = np.array([[1.0, 0.0], [0.0, 1.0j], [0.0, 1.0]]) / np.array([1.0, math.sqrt(2)])
    p = np.array([4.0, 1.0])
    noise = 0.2
    gw1 = abs(g @ w[:, 0]) ** 2  # |1|^2 = 1
    gw2 = abs(g @ w[:, 1]) ** 2  # |(i*i - 0.5)/sqrt 2|^2 = 2.25 / 2
    assert math.isclose(gw1, 1.0) and math.isclose(gw2, 1.125)
    expected = [4.0 * 1.0 / (1.0 * 1.125 + noise), 1.0 * 1.125 / (4.0 * 1.0 + noise)]
    np.testing.assert_allclose(secrecy.eve_sinr(g, w, p, noise), expected, rtol=1e-14)


@pytest.mark.parametrize("combining", ["mmse", "svd"])
def test_secrecy_zero_when_eve_sees_the_uavs_channel(rng, combining):
    """Single-antenna UAV whose row channel and noise equal Eve's: gamma = gamma_e, R_sec = 0;
    with 10x Eve noise, R_sec = log2(1 + gamma) - log2(1 + gamma / 10)."""
    h = _cn(rng, 4, 1, 1, 16) * 1e-5
    g = h[:, 0, 0, :]
    noise = 2e-14
    cfg = LinkConfig(combining=combining)
    res = link.serve_users(h, 40.0, noise, cfg, g_eve=g, eve_noise_w=noise)
    np.testing.assert_allclose(res.eve_sinr, res.sinr, rtol=1e-10)
    np.testing.assert_allclose(res.rate, 0.0, atol=1e-9)
    res10 = link.serve_users(h, 40.0, noise, cfg, g_eve=g, eve_noise_w=10 * noise)
    np.testing.assert_allclose(
        res10.rate, np.log2(1 + res10.sinr) - np.log2(1 + res10.sinr / 10), rtol=1e-9
    )
    with pytest.raises(ValueError, match="eve_noise_w"):
        link.serve_users(h, 40.0, noise, cfg, g_eve=g)


@given(
    g=st.floats(0.0, 1e9, allow_nan=False),
    ge=st.floats(0.0, 1e9, allow_nan=False),
)
@HYP
def test_secrecy_rate_is_positive_part(g, ge):
    r = float(secrecy.secrecy_rate(g, ge))
    assert r >= 0.0
    np.testing.assert_allclose(r, max(math.log2(1 + g) - math.log2(1 + ge), 0.0), atol=1e-12)
    assert float(secrecy.achievable_rate(g)) == pytest.approx(math.log2(1 + g), rel=1e-14, abs=0)


def test_serve_users_on_gbs_with_eve(scenario, rng):
    """GBS with Eve: secrecy = [rate - Eve's rate]^+ <= plain rate, in every realization."""
    xy = np.array([[280.0, 300.0], [330.0, 260.0], [100.0, 100.0]])
    f = fading.rician_fading(rng, (8, 3, 3), 10.0)
    h = channel.a2g_channels(scenario, GBS, xy, _ma(scenario, 3), f)
    g = channel.eve_channel(scenario, fading.rician_fading(rng, (8, 3), 10.0))
    p = float(scenario.tx_power_w[GBS])
    cfg = scenario.config.link
    plain = link.serve_users(h, p, scenario.uav_noise_w, cfg)
    sec = link.serve_users(h, p, scenario.uav_noise_w, cfg, g, scenario.eve_noise_w)
    assert sec.rate.shape == (8, 3) and sec.eve_sinr.shape == (8, 3)
    np.testing.assert_allclose(sec.sinr, plain.sinr, rtol=1e-12)  # Eve is passive
    assert np.all(sec.rate <= plain.rate + 1e-12)
    assert np.all(sec.rate >= 0)
    np.testing.assert_allclose(
        sec.rate, np.maximum(np.log2(1 + sec.sinr) - np.log2(1 + sec.eve_sinr), 0), atol=1e-12
    )
    assert np.all(sec.eve_sinr > 0)  # Eve does overhear something


# --------------------------------------------------------------------------------------
# Whole slot on the scenario
# --------------------------------------------------------------------------------------


def _slot_inputs(scenario, r: int, seed: int = 3):
    u = scenario.num_uavs
    rng = np.random.default_rng(seed)
    xy = np.stack([np.linspace(25, 475, u), rng.uniform(25, 475, u)], -1)
    return xy, _ma(scenario, u), channel.draw_fast_fading(rng, scenario, r)


def test_slot_secrecy_rates_mixed_links(scenario):
    xy, ma, ff = _slot_inputs(scenario, 6)
    links = np.array([-1, 0, 1, 2, 3] * 4)
    out = link.slot_secrecy_rates(scenario, xy, links, ma, 0, ff, PerfectCSI(scenario))
    for arr in (out.rate, out.sinr, out.eve_sinr):
        assert arr.shape == (6, scenario.num_uavs)
        assert np.all(np.isfinite(arr)) and np.all(arr >= 0)
    off = links == -1
    np.testing.assert_array_equal(out.rate[:, off], 0.0)
    np.testing.assert_array_equal(out.sinr[:, off], 0.0)
    np.testing.assert_array_equal(out.eve_sinr[:, links != GBS], 0.0)
    assert np.all(out.eve_sinr[:, links == GBS] > 0)
    assert np.all(out.rate[:, ~off] > 0)  # everyone served gets something at these SNRs
    # Satellite links are deterministic (no fast fading): same rate in every realization.
    leo = links >= LEO0
    np.testing.assert_allclose(out.rate[:, leo], np.broadcast_to(out.rate[:1, leo], (6, 8)))
    np.testing.assert_allclose(out.ergodic_rate(), out.rate.mean(axis=0))


def test_slot_secrecy_rates_capacity_and_index_checks(scenario):
    xy, ma, ff = _slot_inputs(scenario, 2)
    u = scenario.num_uavs
    links = np.full(u, -1)
    links[:8] = GBS  # exactly the capacity: fine
    link.slot_secrecy_rates(scenario, xy, links, ma, 0, ff, PerfectCSI(scenario))
    links[:9] = GBS
    with pytest.raises(ValueError, match="capacity"):
        link.slot_secrecy_rates(scenario, xy, links, ma, 0, ff, PerfectCSI(scenario))
    for bad in (scenario.num_bs, -2):
        links = np.full(u, -1)
        links[3] = bad
        with pytest.raises(ValueError):
            link.slot_secrecy_rates(scenario, xy, links, ma, 0, ff, PerfectCSI(scenario))
    with pytest.raises(ValueError):
        link.slot_secrecy_rates(
            scenario, xy, np.zeros(u, dtype=float), ma, 0, ff, PerfectCSI(scenario)
        )
    with pytest.raises(ValueError):
        link.slot_secrecy_rates(
            scenario, xy, np.zeros(u - 1, dtype=int), ma, 0, ff, PerfectCSI(scenario)
        )


def test_slot_rates_do_not_depend_on_other_base_stations(scenario):
    """BSs use different carriers: a UAV's rate on the ABS is the same whoever the GBS serves,
    and equals serve_users on its own channel with its own fading."""
    xy, ma, ff = _slot_inputs(scenario, 4)
    u = scenario.num_uavs
    a = np.full(u, -1)
    a[[2, 5]] = ABS
    b = a.copy()
    b[[0, 1, 7]] = GBS
    ra = link.slot_secrecy_rates(scenario, xy, a, ma, 0, ff, PerfectCSI(scenario)).rate
    rb = link.slot_secrecy_rates(scenario, xy, b, ma, 0, ff, PerfectCSI(scenario)).rate
    np.testing.assert_allclose(ra[:, [2, 5]], rb[:, [2, 5]], rtol=1e-12)
    h = channel.a2g_channels(scenario, ABS, xy[[2, 5]], ma[[2, 5]], ff.uav[ABS][:, [2, 5]])
    ref = link.serve_users(
        h, float(scenario.tx_power_w[ABS]), scenario.uav_noise_w, scenario.config.link
    )
    np.testing.assert_allclose(ra[:, [2, 5]], ref.rate, rtol=1e-12)


def _noise_w(scenario) -> float:
    """sigma^2 = -174 dBm/Hz + 10 log10(1 MHz) + NF 7 dB = -107 dBm."""
    cfg = scenario.config
    dbm = -174.0 + 10 * math.log10(cfg.uav.bandwidth_hz) + cfg.uav.noise_figure_db
    assert dbm == pytest.approx(-107.0)
    return 10 ** (dbm / 10) * 1e-3


def test_noise_power(scenario):
    np.testing.assert_allclose(scenario.uav_noise_w, _noise_w(scenario), rtol=1e-12)
    np.testing.assert_allclose(scenario.eve_noise_w, _noise_w(scenario), rtol=1e-12)


def test_link_budget_uav_alone_above_the_abs(scenario):
    """A UAV alone on the ABS, straight above it (dH = 75 m, elevation 90 deg).

    Link budget: SNR = P_ABS [46 dBm] - PL + 10 log10(K M) [16 x 4 elements] - sigma^2, with
    PL = FSPL(75 m, 4.7 GHz) + P_LoS eta_LoS + (1 - P_LoS) eta_NLoS and P_LoS(90 deg) = 0.99998.
    Why the simulated mean SNR must sit within 0.3 dB of it: the scattered paths carry only
    1 - P_LoS = 2.5e-5 of the power, so the channel is rank one, sqrt(beta) f a_r a_t^H; MRT at
    the BS and MMSE (= MRC) at the UAV then collect the full array gain K M (the elements are
    isotropic); the only randomness is the Rician |f|^2 with E|f|^2 = 1, whose sample mean
    over 2000 realizations is within ~1.5 % (0.07 dB, 5 standard errors).
    """
    cfg = scenario.config
    r = 2000
    ff = channel.draw_fast_fading(np.random.default_rng(11), scenario, r)
    u = scenario.num_uavs
    xy = np.stack([np.linspace(25, 475, u), np.full(u, 50.0)], -1)
    xy[4] = cfg.abs.position_m[:2]
    links = np.full(u, -1)
    links[4] = ABS
    out = link.slot_secrecy_rates(
        scenario, xy, links, _ma(scenario, u), 0, ff, PerfectCSI(scenario)
    )
    snr_db = 10 * math.log10(out.sinr[:, 4].mean())

    d = cfg.uav.altitude_m - cfg.abs.position_m[2]
    assert d == 75.0
    fspl = 20 * math.log10(d / 1e3) + 20 * math.log10(cfg.abs.carrier_hz / 1e6) + 32.45
    p_los = 1 / (1 + 9.61 * math.exp(-0.16 * (90 - 9.61)))
    pl = fspl + p_los * 1.0 + (1 - p_los) * 20.0
    budget_db = 46.0 - pl + 10 * math.log10(16 * 4) - (-107.0)
    assert abs(snr_db - budget_db) < 0.3, (snr_db, budget_db)
    assert 85.0 < budget_db < 88.0  # ~86.7 dB: a 75 m LoS hop at 40 W is very strong
    # The rate is log2(1 + SNR) per realization, ~28.8 bit/s/Hz on average.
    np.testing.assert_allclose(out.rate[:, 4], np.log2(1 + out.sinr[:, 4]), rtol=1e-12)


def test_link_budget_uav_alone_on_a_satellite(scenario):
    """A UAV alone on LEO1 at slot 0: the A2S channel is rank one with sigma_max^2 = beta K_u K_s,
    so SNR = P_LEO beta K_u K_s / sigma^2 exactly, beta from FSPL + eta_LoS computed here."""
    cfg = scenario.config
    xy, ma, ff = _slot_inputs(scenario, 2)
    links = np.full(scenario.num_uavs, -1)
    links[6] = LEO0
    out = link.slot_secrecy_rates(scenario, xy, links, ma, 0, ff, PerfectCSI(scenario))
    d = float(np.linalg.norm(np.append(xy[6], cfg.uav.altitude_m) - scenario.sat_positions_m[0, 0]))
    lam = SPEED_OF_LIGHT_MPS / cfg.leo.carrier_hz
    pl = 20 * math.log10(4 * math.pi * d / lam) + cfg.channel.eta_los_db
    snr = 10 ** ((cfg.leo.tx_power_dbm - pl + 10 * math.log10(64 * 64) + 107.0) / 10)
    np.testing.assert_allclose(out.sinr[:, 6], snr, rtol=1e-6)
    np.testing.assert_allclose(out.rate[:, 6], math.log2(1 + snr), rtol=1e-9)


@pytest.fixture(scope="module")
def scenario_sat_below_horizon():
    """LEO2 40 deg of orbit arc away: with a 550 km orbit the horizon is at
    arccos(R_E / (R_E + h)) = 23 deg, so LEO2 is below every UAV's horizon."""
    cfg = load_config("paper", overrides=["scenario.leo.pass_offsets_deg=[0.0, 40.0]"])
    return build_scenario(cfg.scenario)


def _below_horizon_slot(sc):
    xy, ma, ff = _slot_inputs(sc, 2)
    links = np.full(sc.num_uavs, -1)
    links[0] = LEO0 + 1
    # The satellite is below the UAV's local horizontal plane (z_ENU < H) at slot 0.
    assert sc.sat_positions_m[1, 0, 2] < sc.uav_altitude_m
    return links, link.slot_secrecy_rates(sc, xy, links, ma, 0, ff, PerfectCSI(sc))


def test_satellite_below_the_horizon_gives_no_rate(scenario_sat_below_horizon):
    _, out = _below_horizon_slot(scenario_sat_below_horizon)
    np.testing.assert_array_equal(out.rate[:, 0], 0.0)


def test_satellite_below_the_horizon_reports_no_sinr(scenario_sat_below_horizon):
    _, out = _below_horizon_slot(scenario_sat_below_horizon)
    np.testing.assert_array_equal(out.sinr[:, 0], 0.0)


# --------------------------------------------------------------------------------------
# Path form (LowRankChannels) against the expanded matrices
# --------------------------------------------------------------------------------------


def _low_rank(rng, r, n, paths, m, k, scale=3e-5):
    """Random channels in path form: unit-modulus steering vectors, CN path gains."""
    rx = np.exp(2j * np.pi * rng.uniform(size=(n, paths, m)))
    tx = np.exp(2j * np.pi * rng.uniform(size=(n, paths, k)))
    return lowrank.LowRankChannels(rx, _cn(rng, r, n, paths) * scale, tx)


@pytest.mark.parametrize(
    ("r", "n", "paths", "m", "k"),
    [
        (5, 4, 3, 4, 16),
        (1, 3, 1, 64, 64),
        (4, 3, 1, 4, 16),
        (4, 1, 3, 4, 16),
        (3, 5, 2, 4, 8),
        (2, 3, 5, 4, 16),
        (3, 2, 3, 1, 16),
        (2, 2, 4, 3, 2),
    ],
)
@pytest.mark.parametrize("combining", ["mmse", "svd"])
def test_serve_users_path_form_equals_matrices(rng, r, n, paths, m, k, combining):
    """serve_users on the factors = serve_users on H = sum_l g_l a_r,l a_t,l^H, for every
    shape branch (L < M, L > M, rank one, one user, K < L), with and without Eve. (More users
    than transmit elements would make the RZF inverse too ill-conditioned to compare.)"""
    ch = _low_rank(rng, r, n, paths, m, k)
    h = ch.dense()
    assert h.shape == (r, n, m, k)
    cfg = LinkConfig(combining=combining, rzf_regularization="mmse")
    g_eve = _cn(rng, r, k) * 1e-5
    for eve in (None, g_eve):
        kw = {} if eve is None else {"g_eve": eve, "eve_noise_w": 3e-14}
        ref = link.serve_users(h, 40.0, 2e-14, cfg, **kw)
        got = link.serve_users(ch, 40.0, 2e-14, cfg, **kw)
        np.testing.assert_allclose(got.sinr, ref.sinr, rtol=1e-8)
        np.testing.assert_allclose(got.rate, ref.rate, rtol=1e-8, atol=1e-12)
        if eve is not None:
            np.testing.assert_allclose(got.eve_sinr, ref.eve_sinr, rtol=1e-8)


def test_path_form_pieces(rng):
    """compressed() keeps H's singular values; v0, v0^H H and H W agree with the matrices."""
    ch = _low_rank(rng, 4, 3, 3, 4, 16)
    h = ch.dense()
    e = ch.compressed()
    assert e.shape == (4, 3, 4, 3)
    np.testing.assert_allclose(
        np.linalg.svd(e, compute_uv=False), np.linalg.svd(h, compute_uv=False)[..., :3], rtol=1e-10
    )
    v0 = beamforming.dominant_left_singular_vectors(ch)
    s_max = np.linalg.svd(h, compute_uv=False)[..., 0]
    np.testing.assert_allclose(
        np.linalg.norm(beamforming.effective_channels(h, v0), axis=-1), s_max, rtol=1e-10
    )
    np.testing.assert_allclose(
        beamforming.effective_channels(ch, v0), beamforming.effective_channels(h, v0), rtol=1e-10
    )
    w = beamforming.rzf_precoders(beamforming.effective_channels(h, v0), 2e-14, 40.0)
    np.testing.assert_allclose(
        beamforming.beamformed_channels(ch, w),
        beamforming.beamformed_channels(h, w),
        rtol=1e-10,
        atol=1e-20,
    )
    sub = ch.take([2, 0])
    np.testing.assert_allclose(sub.dense(), h[:, [2, 0]])


def test_scenario_channels_path_form_equal_matrices(scenario, rng):
    """a2g_factors / a2s_factors expand to a2g_channels / a2s_channels."""
    xy = rng.uniform(0.0, 500.0, (3, 2))
    f = fading.rician_fading(rng, (2, 3, scenario.config.channel.num_paths), 10.0)
    for bs in (GBS, ABS):
        np.testing.assert_allclose(
            channel.a2g_factors(scenario, bs, xy, _ma(scenario, 3), f).dense(),
            channel.a2g_channels(scenario, bs, xy, _ma(scenario, 3), f),
        )
    s = channel.a2s_factors(scenario, LEO0, 0, xy)
    assert s.rx.shape[1] == 1 and s.num_realizations == 1
    np.testing.assert_allclose(s.dense(), channel.a2s_channels(scenario, LEO0, 0, xy))


@pytest.fixture(scope="module")
def scenario_leo_interference():
    """The paper scenario with the satellites' co-channel interference switched on."""
    cfg = load_config("paper", overrides=["scenario.link.leo_interference=true"])
    return build_scenario(cfg.scenario)


def test_leo_interference_matches_the_dense_closed_form(scenario, scenario_leo_interference):
    """Two UAVs, one on each satellite (one user each: RZF = MRT, MMSE = matched filter):
    SINR = P |v^H H w|^2 / (P' |v^H H' w'|^2 + sigma^2), every factor from the dense A2S
    matrices and their SVD; off (the paper's SINR): no interference term."""
    sc = scenario_leo_interference
    xy, ma, ff = _slot_inputs(sc, 2)
    links = np.full(sc.num_uavs, -1)
    a, c = 3, 11
    links[a], links[c] = LEO0, LEO0 + 1
    elev = link.satellite_elevations_deg(sc, 0, xy)
    assert np.all(elev[:, [a, c]] > 0)  # both satellites above both UAVs' horizon
    on = link.slot_secrecy_rates(sc, xy, links, ma, 0, ff, PerfectCSI(sc))
    off = link.slot_secrecy_rates(scenario, xy, links, ma, 0, ff, PerfectCSI(scenario))
    p = sc.tx_power_w
    noise = sc.uav_noise_w

    def dense(b, u):
        return channel.a2s_channels(sc, b, 0, xy[[u]])[0, 0]  # (K_u, K_s)

    for u, b, other_u, b2 in ((a, LEO0, c, LEO0 + 1), (c, LEO0 + 1, a, LEO0)):
        uu, s, _ = np.linalg.svd(dense(b, u))
        v = uu[:, 0]  # the matched combiner
        w2 = np.conj(np.linalg.svd(dense(b2, other_u))[2][0])  # the other UAV's MRT precoder
        signal = p[b] * s[0] ** 2
        interference = p[b2] * abs(np.conj(v) @ dense(b2, u) @ w2) ** 2
        np.testing.assert_allclose(on.sinr[:, u], signal / (interference + noise), rtol=1e-7)
        np.testing.assert_allclose(off.sinr[:, u], signal / noise, rtol=1e-7)
        assert interference > 0
    # The A2G links are untouched.
    np.testing.assert_array_equal(on.sinr[:, links < LEO0], off.sinr[:, links < LEO0])


def test_leo_interference_needs_two_serving_satellites_and_a_visible_one(
    scenario_leo_interference,
):
    sc = scenario_leo_interference
    xy, ma, ff = _slot_inputs(sc, 2)
    links = np.full(sc.num_uavs, -1)
    links[[3, 4]] = LEO0  # one satellite serving: nothing from the other
    got = link.slot_secrecy_rates(sc, xy, links, ma, 0, ff, PerfectCSI(sc))
    ref = link.slot_secrecy_rates(
        build_scenario(load_config("paper").scenario), xy, links, ma, 0, ff, PerfectCSI(sc)
    )
    np.testing.assert_allclose(got.sinr, ref.sinr, rtol=1e-12)
    below = build_scenario(
        load_config(
            "paper",
            overrides=[
                "scenario.link.leo_interference=true",
                "scenario.leo.pass_offsets_deg=[0.0, 40.0]",
            ],
        ).scenario
    )
    links[11] = LEO0 + 1  # LEO2 below the horizon: it serves no one and interferes with no one
    out = link.satellite_interference_w(
        below, PerfectCSI(below), 0, xy, links, link.satellite_elevations_deg(below, 0, xy)
    )
    np.testing.assert_array_equal(out[LEO0], 0.0)
    with pytest.raises(ValueError, match="interference_w"):
        link.serve_users(
            channel.a2g_factors(sc, GBS, xy[:2], ma[:2], ff.uav[GBS][:, :2]),
            40.0,
            noise_w=1e-13,
            link=LinkConfig(),
            interference_w=np.zeros(2),
        )
