"""CSI sources (Sec. III-A, V-E): acquisition counting, candidate gains, slot rates, map checks.

The default-density map is built at most once per session: the fixture below goes through
``load_or_build`` in the same session-temporary cache as ``tests/test_ckm.py``, so whichever
module runs second loads the file. Cheap tests use an *exact-feature* map (the true features
sampled on a 10 m grid, no Kriging), which isolates the CSI plumbing from Kriging error.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from sagin.ckm.csi import CKMCSI, PerfectCSI
from sagin.ckm.features import path_features
from sagin.ckm.kriging import CKMError, VariogramFit
from sagin.ckm.map import ChannelKnowledgeMap, load_or_build, map_key
from sagin.config import load_config
from sagin.phy import channel, link
from sagin.phy.reference import slot_secrecy_rates_loop
from sagin.phy.scenario import ABS, GBS, LEO0, build_scenario
from sagin.phy.units import SPEED_OF_LIGHT_MPS


@pytest.fixture(scope="session")
def default_map(scenario, paper_cfg, tmp_path_factory) -> ChannelKnowledgeMap:
    """The default-density map, built at most once per session (shared with test_ckm.py)."""
    cache = tmp_path_factory.getbasetemp() / "ckm-default-cache"
    cfg = dataclasses.replace(paper_cfg.ckm, cache_dir=str(cache))
    return load_or_build(scenario, cfg, progress=False)


def _exact_map(scenario, scenario_hash: str | None = None) -> ChannelKnowledgeMap:
    """True features on a 10 m grid: a map whose only error is the spline between nodes."""
    g = np.linspace(0.0, 500.0, 51)
    xx, yy = np.meshgrid(g, g)
    pts = np.stack([xx, yy], -1)
    feats = np.stack(
        [
            np.moveaxis(path_features(channel.a2g_paths(scenario, bs, pts)), -1, 0)
            for bs in (GBS, ABS)
        ]
    )
    fits = tuple(
        tuple(VariogramFit("constant", (0.0,), 0.0) for _ in range(feats.shape[1]))
        for _ in range(2)
    )
    return ChannelKnowledgeMap(
        g,
        g,
        feats,
        scenario.config.channel.num_paths,
        map_key(scenario) if scenario_hash is None else scenario_hash,
        "test",
        fits,
    )


@pytest.fixture(scope="module")
def exact_map(scenario) -> ChannelKnowledgeMap:
    return _exact_map(scenario)


@pytest.fixture(scope="module")
def candidates(scenario) -> np.ndarray:
    """(S, M, 2) nominal array under every rigid-body shift."""
    return scenario.ma_nominal_m[None] + scenario.ma_shifts_m[:, None, :]


def _swarm(rng: np.random.Generator, scenario, with_idle: bool = True):
    """Random positions, links within capacity (a few UAVs unserved), shifts, fading."""
    u = scenario.num_uavs
    pos = rng.uniform(0.0, 500.0, (u, 2))
    slots = np.repeat(np.arange(scenario.num_bs), scenario.capacity)
    links = rng.permutation(slots)[:u]
    if with_idle:
        links[rng.choice(u, 2, replace=False)] = -1
    shifts = rng.integers(0, len(scenario.ma_shifts_m), u)
    ma = scenario.ma_nominal_m[None] + scenario.ma_shifts_m[shifts][:, None]
    fading = channel.draw_fast_fading(rng, scenario, num_realizations=8)
    return pos, links, ma, fading


# --------------------------------------------------------------------------------------
# Acquisition counting
# --------------------------------------------------------------------------------------


def test_perfect_csi_counts_acquisitions(scenario, candidates):
    csi = PerfectCSI(scenario)
    u = scenario.num_uavs
    assert csi.acquisitions.shape == (u,) and csi.total_acquisitions == 0
    pos = scenario.starts_m
    csi.candidate_gains(pos, 0, candidates)
    np.testing.assert_array_equal(csi.acquisitions, np.ones(u))
    csi.candidate_gains(pos, 3, candidates)
    np.testing.assert_array_equal(csi.acquisitions, np.full(u, 2))
    csi.acquire(agents=[0, 3], count=5)
    expected = np.full(u, 2)
    expected[[0, 3]] += 5
    np.testing.assert_array_equal(csi.acquisitions, expected)
    csi.acquire()
    np.testing.assert_array_equal(csi.acquisitions, expected + 1)
    assert csi.total_acquisitions == int((expected + 1).sum()) == 2 * u + 10 + u
    csi.acquire(agents=[7], count=0)
    assert csi.total_acquisitions == 3 * u + 10
    csi.reset_counters()
    np.testing.assert_array_equal(csi.acquisitions, 0)
    assert csi.total_acquisitions == 0


def test_perfect_csi_rejects_negative_count(scenario):
    csi = PerfectCSI(scenario)
    csi.acquire(agents=[1])
    with pytest.raises(ValueError, match="count"):
        csi.acquire(agents=[1, 2], count=-1)
    with pytest.raises(ValueError, match="count"):
        csi.acquire(count=-3)
    assert csi.total_acquisitions == 1 and csi.acquisitions[1] == 1


def test_candidate_gains_agents_argument(scenario, candidates):
    csi = PerfectCSI(scenario)
    few = scenario.starts_m[:5]
    with pytest.raises(ValueError, match="agents="):
        csi.candidate_gains(few, 0, candidates)
    assert csi.total_acquisitions == 0
    g = csi.candidate_gains(few, 0, candidates, agents=[4, 9])
    assert g.shape == (5, scenario.num_bs, len(candidates))
    expected = np.zeros(scenario.num_uavs, np.int64)
    expected[[4, 9]] = 1
    np.testing.assert_array_equal(csi.acquisitions, expected)
    csi.candidate_gains(scenario.starts_m, 0, candidates, agents=[])  # an evaluation, no one's
    np.testing.assert_array_equal(csi.acquisitions, expected)
    # Same gains whoever is charged for them.
    np.testing.assert_array_equal(g, csi.candidate_gains(few, 0, candidates, agents=[]))


def test_ckm_csi_never_counts(scenario, exact_map, candidates, rng):
    csi = CKMCSI(scenario, exact_map)
    for slot in range(5):
        csi.candidate_gains(rng.uniform(0, 500, (scenario.num_uavs, 2)), slot, candidates)
        csi.acquire(agents=[0, 3], count=5)
        csi.acquire()
    csi.candidate_gains(scenario.starts_m[:3], 0, candidates, agents=[0, 1, 2])
    pos, links, ma, fading = _swarm(rng, scenario)
    csi.slot_rates(pos, links, ma, 0, fading)
    np.testing.assert_array_equal(csi.acquisitions, 0)
    assert csi.total_acquisitions == 0


# --------------------------------------------------------------------------------------
# Candidate gains
# --------------------------------------------------------------------------------------


def _leo_gain(scenario, sat: int, slot: int, pos_2d: np.ndarray) -> np.ndarray:
    """beta K_u K_s from the free-space formula, written out here."""
    cfg = scenario.config
    lam = SPEED_OF_LIGHT_MPS / cfg.leo.carrier_hz
    rx = np.concatenate([pos_2d, np.full((len(pos_2d), 1), cfg.uav.altitude_m)], -1)
    d = np.linalg.norm(rx - scenario.sat_positions_m[sat, slot], axis=-1)
    pl_db = 20 * np.log10(4 * math.pi * d / lam) + cfg.channel.eta_los_db
    k_u = cfg.uav.ula_elements
    k_s = scenario.sat_elements_m.shape[2]
    assert k_u == scenario.uav_ula_m.shape[0] and k_s == math.prod(cfg.leo.array_shape)
    return 10 ** (-pl_db / 10) * k_u * k_s


@pytest.mark.parametrize("slot", [0, 17, 40])
def test_candidate_gains_shape_and_leo_entries(scenario, candidates, rng, slot):
    u, s = scenario.num_uavs, len(candidates)
    pos = rng.uniform(0.0, 500.0, (u, 2))
    g = PerfectCSI(scenario).candidate_gains(pos, slot, candidates)
    assert g.shape == (u, scenario.num_bs, s) and g.dtype == np.float64
    assert np.all(np.isfinite(g))
    assert np.all(g[:, [GBS, ABS]] > 0)
    elev = link.satellite_elevations_deg(scenario, slot, pos)
    assert np.all(elev > 0)  # the paper's passes stay above the horizon over the area
    for b in range(LEO0, scenario.num_bs):
        leo = g[:, b]
        assert np.all(leo > 0)
        np.testing.assert_array_equal(leo, np.broadcast_to(leo[:, :1], leo.shape))
        np.testing.assert_allclose(leo[:, 0], _leo_gain(scenario, b - LEO0, slot, pos), rtol=1e-10)
        # ... which is ||H^A2S||_F^2 of the LoS channel.
        h = channel.a2s_channels(scenario, b, slot, pos)[0]
        np.testing.assert_allclose(leo[:, 0], np.sum(np.abs(h) ** 2, (-2, -1)), rtol=1e-10)


def test_candidate_gains_zero_below_horizon(scenario, candidates):
    sat = scenario.sat_positions_m.copy()
    sat[1, 0] = [8e5, -3e5, -2e5]  # LEO2 below the local horizon at slot 0
    hidden = dataclasses.replace(scenario, sat_positions_m=sat)
    g = PerfectCSI(hidden).candidate_gains(hidden.starts_m, 0, candidates)
    np.testing.assert_array_equal(g[:, LEO0 + 1], 0.0)
    assert np.all(g[:, LEO0] > 0)
    g1 = PerfectCSI(hidden).candidate_gains(hidden.starts_m, 1, candidates)
    assert np.all(g1[:, LEO0 + 1] > 0)  # the next slot is untouched


@pytest.mark.parametrize("bs", [GBS, ABS])
def test_a2g_candidate_gain_is_sigma_max_squared(scenario, candidates, rng, bs):
    """Each A2G entry is sigma_max^2 (np.linalg.svd) of the channel with fading set to 1."""
    u, L = scenario.num_uavs, scenario.config.channel.num_paths
    pos = rng.uniform(0.0, 500.0, (u, 2))
    g = PerfectCSI(scenario).candidate_gains(pos, 0, candidates, agents=[])
    ones = np.ones((1, u, L))
    for s, cand in enumerate(candidates):
        ma = np.broadcast_to(cand, (u, *cand.shape))
        h = channel.a2g_channels(scenario, bs, pos, ma, ones)[0]  # (U, M, K)
        sigma = np.linalg.svd(h, compute_uv=False)[:, 0]
        np.testing.assert_allclose(g[:, bs, s], sigma**2, rtol=1e-9)
    # The shift matters on the scale of a wavelength: the candidates are not all equal.
    assert np.all(np.ptp(g[:, bs], axis=-1) > 1e-5 * g[:, bs].max(-1))


def test_candidate_gains_per_uav_candidates(scenario, candidates, rng):
    """(U, S, M, 2) per-UAV candidates give each UAV its own column set."""
    u = scenario.num_uavs
    pos = rng.uniform(0.0, 500.0, (u, 2))
    perm = np.stack([rng.permutation(len(candidates)) for _ in range(u)])
    per_uav = candidates[perm]  # (U, S, M, 2)
    csi = PerfectCSI(scenario)
    g_shared = csi.candidate_gains(pos, 0, candidates, agents=[])
    g_own = csi.candidate_gains(pos, 0, per_uav, agents=[])
    np.testing.assert_allclose(
        g_own, np.take_along_axis(g_shared, perm[:, None, :], -1), rtol=1e-12
    )


def test_ckm_candidate_gains_close_to_truth(scenario, exact_map, candidates, rng):
    """With exact features on the grid, the map's gains differ from the truth only by the
    spline between nodes; the satellite entries (ephemerides) are identical."""
    pos = rng.uniform(0.0, 500.0, (scenario.num_uavs, 2))
    g_true = PerfectCSI(scenario).candidate_gains(pos, 5, candidates)
    g_map = CKMCSI(scenario, exact_map).candidate_gains(pos, 5, candidates)
    np.testing.assert_array_equal(g_map[:, LEO0:], g_true[:, LEO0:])
    err_db = np.abs(10 * np.log10(g_map[:, :LEO0] / g_true[:, :LEO0]))
    assert np.max(err_db) < 0.1, np.max(err_db)


# --------------------------------------------------------------------------------------
# Slot rates
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_perfect_csi_slot_rates_are_the_true_channel(scenario, seed):
    rng = np.random.default_rng(seed)
    pos, links, ma, fading = _swarm(rng, scenario)
    got = PerfectCSI(scenario).slot_rates(pos, links, ma, 4, fading)
    # The per-UAV loops of sagin.phy.reference, written independently of the batched code.
    ref = slot_secrecy_rates_loop(scenario, pos, links, ma, 4, fading)
    np.testing.assert_allclose(got.rate, ref, rtol=1e-8, atol=1e-9)
    assert got.rate.shape == (8, scenario.num_uavs)
    assert np.all(got.rate[:, links == -1] == 0)
    assert np.all(got.ergodic_rate()[links >= 0] > 0)


def _sum_rate_errors(scenario, source, num_trials: int, seed: int) -> list[float]:
    rng = np.random.default_rng(seed)
    perfect = PerfectCSI(scenario)
    errors = []
    for trial in range(num_trials):
        pos, links, ma, fading = _swarm(rng, scenario, with_idle=False)
        r_true = perfect.slot_rates(pos, links, ma, trial, fading)
        r_map = source.slot_rates(pos, links, ma, trial, fading)
        # LEO links use the ephemerides in both sources: identical rates.
        leo = links >= LEO0
        np.testing.assert_array_equal(r_map.rate[:, leo], r_true.rate[:, leo])
        t, m = r_true.ergodic_rate().sum(), r_map.ergodic_rate().sum()
        errors.append(abs(m - t) / t)
    return errors


def test_ckm_csi_slot_rates_exact_map(scenario, exact_map):
    errors = _sum_rate_errors(scenario, CKMCSI(scenario, exact_map), 6, seed=21)
    assert max(errors) < 1e-3, errors


@pytest.mark.slow
def test_ckm_csi_slot_rates_default_map(scenario, default_map):
    """Same inputs (positions, links, shifts, fading) through the map: sum rate within 5 %."""
    source = CKMCSI(scenario, default_map)
    errors = _sum_rate_errors(scenario, source, 10, seed=99)
    assert max(errors) < 0.05, errors
    assert np.mean(errors) < 0.01, errors  # the report measures 0.2 % (SEE relative error)


# --------------------------------------------------------------------------------------
# Map checks
# --------------------------------------------------------------------------------------


def test_ckm_csi_refuses_another_scenarios_map(scenario, exact_map):
    other = build_scenario(load_config("paper", overrides=["scenario.seed=1"]).scenario)
    assert map_key(other) != map_key(scenario)
    with pytest.raises(CKMError, match=map_key(other)):
        CKMCSI(other, exact_map)
    with pytest.raises(CKMError, match="scenario"):
        CKMCSI(scenario, _exact_map(scenario, scenario_hash="0123456789abcdef"))
    CKMCSI(scenario, exact_map)  # the matching map is accepted


def test_ckm_csi_paths_come_from_the_map(scenario, exact_map, rng):
    pos = rng.uniform(0.0, 500.0, (7, 2))
    csi = CKMCSI(scenario, exact_map)
    for bs in (GBS, ABS):
        got, ref = csi.a2g_paths(bs, pos), exact_map.paths(bs, pos)
        for a, b in zip(got, ref, strict=True):
            np.testing.assert_array_equal(a, b)
    with pytest.raises(CKMError, match="outside the mapped area"):
        csi.a2g_paths(GBS, [[-5.0, 10.0]])


def test_paths_memo_is_keyed_by_position_values(scenario, rng):
    """The per-BS memo answers a repeat at the same positions and never a stale one."""
    csi = PerfectCSI(scenario)
    pos = rng.uniform(0.0, 500.0, (scenario.num_uavs, 2))
    first = csi.paths(GBS, pos)
    assert csi.paths(GBS, pos.copy()) is first  # same values: the remembered paths
    assert csi.paths(ABS, pos) is not first  # per BS
    pos[0, 0] += 1.0  # changed in place: fresh paths, equal to the direct computation
    moved = csi.paths(GBS, pos)
    assert moved is not first
    np.testing.assert_array_equal(moved.power, channel.a2g_paths(scenario, GBS, pos).power)
    assert not np.array_equal(moved.power[0], first.power[0])
    assert csi.paths(GBS, pos[:3]) is not moved  # another shape is another key


def test_remembered_paths_are_read_only(scenario, rng):
    csi = PerfectCSI(scenario)
    paths = csi.paths(GBS, rng.uniform(0.0, 500.0, (scenario.num_uavs, 2)))
    with pytest.raises(ValueError, match="read-only"):
        paths.power[0, 0] = 1.0
