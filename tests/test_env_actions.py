"""SwarmEnv's masks and resolver: invalid actions, capacity and link masks, per-antenna MA,
collisions.

Constraints are checked independently of the environment's own counters (see ``envcheck.py``).
"""

from __future__ import annotations

import warnings
from collections.abc import Callable

import numpy as np
import pytest

# pytest puts tests/ on sys.path (rootdir conftest, no package).
from envcheck import (
    Checker,
    area_centre,
    assert_same_state,
    heading_towards,
    make_env,
    outward_targets,
    random_actions,
    random_policy,
    run_episode,
    segments,
    snapshot,
    steer,
)

from sagin.ckm.csi import PerfectCSI
from sagin.env.actions import InvalidActionError
from sagin.env.swarm import SwarmEnv
from sagin.phy.scenario import GBS

# --------------------------------------------------------------------------------------
# Invalid actions
# --------------------------------------------------------------------------------------


def _valid(env: SwarmEnv) -> np.ndarray:
    return random_actions(env, np.random.default_rng(0))


BAD_ACTIONS: dict[str, Callable[[np.ndarray, np.ndarray], np.ndarray]] = {
    "negative heading": lambda a, nv: np.where(np.arange(a.shape[1]) == 0, -1, a),
    "negative link": lambda a, nv: np.where(np.arange(a.shape[1]) == 1, -1, a),
    "heading == nvec": lambda a, nv: np.where(np.arange(a.shape[1]) == 0, nv[0], a),
    "link == nvec": lambda a, nv: np.where(np.arange(a.shape[1]) == 1, nv[1], a),
    "shift == nvec": lambda a, nv: np.where(np.arange(a.shape[1]) == 2, nv[2], a),
    "shift huge": lambda a, nv: np.where(np.arange(a.shape[1]) == 2, 10**9, a),
    "float 1.5": lambda a, nv: np.where(np.arange(a.shape[1]) == 1, 1.5, a.astype(float)),
    "float -0.5": lambda a, nv: np.where(np.arange(a.shape[1]) == 0, -0.5, a.astype(float)),
    "NaN": lambda a, nv: np.where(np.arange(a.shape[1]) == 2, np.nan, a.astype(float)),
    "inf": lambda a, nv: np.where(np.arange(a.shape[1]) == 0, np.inf, a.astype(float)),
    "1-D": lambda a, nv: a[0],
    "3-D": lambda a, nv: a[None],
    "missing column": lambda a, nv: a[:, :2],
    "extra column": lambda a, nv: np.concatenate([a, a[:, :1]], axis=1),
    "scalar": lambda a, nv: np.int64(0),
}


@pytest.mark.parametrize("name", list(BAD_ACTIONS))
def test_out_of_range_action_raises_and_leaves_state_unchanged(name):
    env, twin = make_env(), make_env()
    for e in (env, twin):
        e.reset(seed=8)
        e.step(_valid(e))
    before = snapshot(env)
    bad = BAD_ACTIONS[name](_valid(env), env.action_space.nvec)
    with pytest.raises(InvalidActionError):
        env.step(bad)
    assert_same_state(before, snapshot(env))
    # Nothing was drawn either: the next valid step matches the twin's.
    a = _valid(env)
    out, ref = env.step(a), twin.step(a)
    np.testing.assert_array_equal(out[1], ref[1])
    np.testing.assert_array_equal(env.positions, twin.positions)


def test_float_integral_actions_are_accepted():
    env, twin = make_env(), make_env()
    env.reset(seed=1)
    twin.reset(seed=1)
    a = _valid(env)
    np.testing.assert_array_equal(env.step(a.astype(np.float64))[1], twin.step(a)[1])


@pytest.mark.parametrize("rows", [6, 4, 0])
def test_wrong_number_of_rows_raises_invalid_action(rows):
    env = make_env()
    env.reset(seed=0)
    before = snapshot(env)
    bad = np.tile(_valid(env)[:1], (rows, 1))
    with pytest.raises(InvalidActionError):
        env.step(bad)
    assert_same_state(before, snapshot(env))


def test_float_beyond_int64_raises_invalid_action_cleanly():
    env = make_env()
    env.reset(seed=0)
    before = snapshot(env)
    bad = _valid(env).astype(np.float64)
    bad[0, 2] = 1e30
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        with pytest.raises(InvalidActionError, match="1e"):
            env.step(bad)
    assert_same_state(before, snapshot(env))


@pytest.mark.parametrize("dtype", [complex, object])
def test_non_real_action_dtypes_raise_invalid_action(dtype):
    env = make_env()
    env.reset(seed=0)
    before = snapshot(env)
    bad = _valid(env).astype(dtype)
    if dtype is complex:
        bad = bad + 1j
    with pytest.raises(InvalidActionError):
        env.step(bad)
    assert_same_state(before, snapshot(env))


def test_list_actions_are_accepted():
    env, twin = make_env(), make_env()
    env.reset(seed=2)
    twin.reset(seed=2)
    a = _valid(env)
    np.testing.assert_array_equal(env.step(a.tolist())[1], twin.step(a)[1])


def _fly_west_once(env: SwarmEnv) -> None:
    """From the start line (x = 25 m) one 20 m step west: now heading west is masked out."""
    a = _valid(env)
    a[:, 0] = 4  # theta = pi
    env.step(a)
    np.testing.assert_allclose(env.positions[:, 0], 5.0)


def test_masked_out_actions_raise_by_default():
    env = make_env()
    env.reset(seed=0)
    _fly_west_once(env)
    m = env.action_masks()
    assert not m[:, 4].any() and not m[:, 3].any() and not m[:, 5].any()
    before = snapshot(env)
    a = _valid(env)
    a[2, 0] = 3
    with pytest.raises(InvalidActionError, match="masked"):
        env.step(a)
    assert_same_state(before, snapshot(env))
    # NoLink: only the GBS may be requested; NoMA: only the zero shift.
    for opts, dim, value in (({"link": "gbs"}, 1, 2), ({"ma": "fixed"}, 2, 0)):
        e = make_env(**opts)
        e.reset(seed=0)
        a = _valid(e)
        a[0, dim] = value
        before = snapshot(e)
        with pytest.raises(InvalidActionError):
            e.step(a)
        assert_same_state(before, snapshot(e))


def test_masked_out_action_is_resolved_to_the_nearest_allowed_one():
    env = make_env(invalid_action="resolve")
    env.reset(seed=0)
    _fly_west_once(env)
    chk = Checker(env)
    a = _valid(env)
    a[:, 0] = 4  # masked; allowed {0, 1, 2, 6, 7}: nearest index 2 and 6, the first wins
    p = env.positions.copy()
    env.step(a)
    np.testing.assert_allclose(env.positions - p, np.tile([0.0, 20.0], (5, 1)), atol=1e-9)
    chk.check_state()
    # The rest of the mission with every sub-action drawn ignoring the masks.
    rng = np.random.default_rng(0)
    nvec = env.action_space.nvec
    while env.slot < env.num_slots:
        env.step(rng.integers(0, nvec, size=(5, nvec.size)))
        chk.check_state()
    np.testing.assert_allclose(env.positions, env.scenario.goals_m, atol=1e-9)


def test_resolved_actions_are_counted_in_info():
    env = make_env(invalid_action="resolve")
    env.reset(seed=0)
    _fly_west_once(env)
    a = _valid(env)
    a[:, 0] = 4  # masked for all 5 UAVs, replaced by heading 2
    info = env.step(a)[4]
    assert sum(info["overrides"].values()) >= 5, info["overrides"]


def test_resolved_heading_is_the_angularly_nearest_allowed_one():
    env = make_env(invalid_action="resolve")
    env.reset(seed=0)
    a = np.tile([2, GBS, 4], (5, 1))  # one step north: UAV 4 at y = 495
    env.step(a)
    a[:, 0] = 0
    for _ in range(23):  # then east to x = 485
        env.step(a)
    np.testing.assert_allclose(env.positions[4], [485.0, 495.0])
    np.testing.assert_array_equal(env.action_masks()[4, :8], [0, 0, 0, 0, 1, 1, 1, 1])
    p = env.positions[4].copy()
    a[:, 0] = 6
    a[4, 0] = 1
    env.step(a)
    theta = np.pi / 4 * 7  # SE
    np.testing.assert_allclose(
        env.positions[4] - p, 20 * np.array([np.cos(theta), np.sin(theta)]), atol=1e-9
    )


# --------------------------------------------------------------------------------------
# Capacity (eq. association_capacity) and the link masks
# --------------------------------------------------------------------------------------

SMALL_CAPACITY = ("scenario.gbs.capacity=2", "scenario.abs.capacity=2", "scenario.leo.capacity=1")


@pytest.mark.parametrize("bs", [0, 1, 2, 3])
def test_every_uav_asks_the_same_bs(bs):
    """All 5 UAVs ask BS ``bs`` (C = 2, 2, 1, 1): it keeps the C with the largest gain of their
    chosen configuration, the others move to an allowed BS with room (6 places for 5)."""
    env = make_env(*SMALL_CAPACITY)
    sc = env.scenario
    env.reset(seed=bs)
    rng = np.random.default_rng(bs)
    a = random_actions(env, rng)
    a[:, 1] = bs
    info = env.step(a)[4]
    cap = int(sc.capacity[bs])
    served = np.flatnonzero(env.links == bs)
    # Independent priority: the chosen configuration's gain at the new positions.
    configs = sc.ma_nominal_m[None] + sc.ma_shifts_m[:, None, :]
    gains = PerfectCSI(sc).candidate_gains(env.positions, 1, configs)[np.arange(5), :, a[:, 2]]
    order = np.lexsort((np.arange(5), -gains[:, bs]))
    np.testing.assert_array_equal(np.sort(served), np.sort(order[:cap]))
    assert np.all(env.links >= 0) and info["overrides"]["link"] == 5 - cap
    load = np.bincount(env.links, minlength=sc.num_bs)
    assert np.all(load <= sc.capacity)
    # The full BS is masked for the others, incumbents keep it; then the whole mission.
    m = env.action_masks()[:, segments(env)[1]]
    np.testing.assert_array_equal(m[:, bs], env.links == bs)
    chk = Checker(env)
    chk.start(*env.reset(seed=bs))
    policy = steer(lambda e: e.scenario.goals_m, random_policy(bs), link=bs)
    for _ in range(env.num_slots):
        masks = env.action_masks().copy()
        chk.step(env.step(policy(env)), masks)


def test_capacity_below_swarm_size_leaves_uavs_unserved():
    """C = 1 everywhere, 4 places for 5 UAVs all asking the GBS: one unserved per slot; when
    every BS is full the unserved UAV's mask allows every visible BS (never all false)."""
    env = make_env("scenario.gbs.capacity=1", "scenario.abs.capacity=1", "scenario.leo.capacity=1")
    chk = Checker(env)
    chk.start(*env.reset(seed=0))
    policy = steer(lambda e: e.scenario.goals_m, random_policy(0), link=GBS)
    first = None
    for n in range(env.num_slots):
        masks = env.action_masks().copy()
        info = chk.step(env.step(policy(env)), masks)
        assert info["overrides"]["unserved"] == 1 and np.sum(env.links < 0) == 1
        if first is None:
            first = env.links.copy()
        lm = env.action_masks()[:, segments(env)[1]]
        if n + 1 < env.num_slots:
            out = np.flatnonzero(env.links < 0)[0]
            assert lm[out].all()  # every BS full: all visible BSs allowed
        served = first >= 0
        np.testing.assert_array_equal(env.links[served], first[served])  # incumbents stay


def test_nolink_variant_serves_at_most_capacity_on_the_gbs():
    env = make_env("scenario.gbs.capacity=2", link="gbs")
    chk = Checker(env)
    chk.start(*env.reset(seed=1))
    policy = random_policy(1)
    kept = None
    for _ in range(env.num_slots):
        masks = env.action_masks().copy()
        lm = masks[:, segments(env)[1]]
        assert lm[:, GBS].all() and not lm[:, GBS + 1 :].any()
        info = chk.step(env.step(policy(env)), masks)
        assert set(np.unique(env.links)) == {-1, GBS}
        assert np.sum(env.links == GBS) == 2 and info["overrides"]["unserved"] == 3
        assert info["link_shares"]["none"] == pytest.approx(0.6)
        kept = env.links.copy() if kept is None else kept
        np.testing.assert_array_equal(env.links, kept)  # incumbents keep their place
    full = make_env(link="gbs")  # C_GBS = 8 >= 5: everyone on the GBS
    run_episode(full, random_policy(2))
    assert np.all(full.history()["links"] == GBS)


# --------------------------------------------------------------------------------------
# Per-antenna MA mode (eq. problem_c7)
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("point", [0, 24, 48, 6])
def test_all_antennas_on_one_grid_point(point):
    """Every UAV puts its M antennas on grid point ``point`` (corner, centre, corners): the
    resolver moves M - 1 of them; spacing and region hold."""
    env = make_env(ma_mode="antenna")
    m = env.scenario.config.ma.num_antennas

    def policy(e: SwarmEnv) -> np.ndarray:
        a = random_actions(e, np.random.default_rng(e.slot))
        a[:, 2:] = point
        return a

    chk = run_episode(env, policy)
    assert all(i["overrides"]["ma_spacing"] == 5 * (m - 1) for i in chk.infos)


def test_adjacent_grid_points_closer_than_the_minimum_spacing():
    """A 21 x 21 grid (pitch 0.4 lambda < d~_min = 0.5 lambda): antennas on a 2 x 2 block of
    adjacent points all conflict; the resolver restores the spacing."""
    env = make_env("scenario.ma.grid_points_per_axis=21", ma_mode="antenna")
    n = 21
    pitch = np.diff(np.unique(env.scenario.ma_grid_m[:, 0]))[0]
    assert pitch < env.scenario.ma_min_spacing_m

    def policy(e: SwarmEnv) -> np.ndarray:
        a = random_actions(e, np.random.default_rng(e.slot))
        g = 10 * n + 10 + (e.slot % 5)
        a[:, 2:] = [g, g + 1, g + n, g + n + 1]
        return a

    chk = run_episode(env, policy)
    assert all(i["overrides"]["ma_spacing"] > 0 for i in chk.infos)


def test_ma_spacing_resolver_on_a_saturated_grid():
    env = make_env(
        "scenario.ma.grid_points_per_axis=3",
        "scenario.ma.min_spacing_wavelengths=6",
        "scenario.ma.nominal_spacing_wavelengths=6",
        ma_mode="antenna",
    )
    chk = Checker(env)
    chk.start(*env.reset(seed=0))
    a = random_actions(env, np.random.default_rng(0))
    a[:, 2:] = 1
    masks = env.action_masks().copy()
    chk.step(env.step(a), masks)


# --------------------------------------------------------------------------------------
# Collision resolver (eq. mobility_collision)
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("target", ["centre", "uav0", "uav2", "outward"])
def test_adversarial_headings_quick(target):
    env = make_env()
    targets = {
        "centre": area_centre,
        "uav0": lambda e: e.positions[0],
        "uav2": lambda e: e.positions[2],
        "outward": outward_targets,
    }[target]
    chk = run_episode(env, steer(targets, random_policy(3), link=GBS), seed=3)
    if target == "centre":
        assert chk.overrides["collision"] > 0  # the resolver was exercised


def _mirror_targets(e: SwarmEnv) -> np.ndarray:
    """Every UAV heads for the middle of the area at its mirrored goal height: neighbours
    swap sides and their paths must cross again late, with little slack left."""
    g = e.scenario.goals_m
    return np.stack([np.full(len(g), 250.0), 500.0 - g[:, 1]], 1)


def test_crossing_paths_late_in_the_mission_u8_dmin10():
    env = make_env("scenario.uav.count=8", "scenario.uav.min_separation_m=10")

    def policy(e: SwarmEnv) -> np.ndarray:
        a = np.zeros((e.num_agents, 3), np.int64)
        a[:, 2] = 4  # zero shift
        lm = e.action_masks()[:, segments(e)[1]]
        a[:, 1] = np.argmax(lm, axis=1)
        tgt = _mirror_targets(e)
        for u in range(e.num_agents):
            a[u, 0] = heading_towards(e, u, tgt[u] - e.positions[u])
        return a

    run_episode(env, policy)


def test_random_policy_u20_dmin5_infeasible():
    env = make_env("scenario.uav.count=20", "scenario.uav.min_separation_m=5")
    run_episode(env, random_policy(462891), seed=341)
