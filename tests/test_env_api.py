"""SwarmEnv's API, spaces and lifecycle, the CKM source and seeding.

Constraints are checked independently of the environment's own counters (see ``envcheck.py``).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

# pytest puts tests/ on sys.path (rootdir conftest, no package).
from envcheck import (
    CHEAP,
    FAST,
    area_bounds,
    area_centre,
    individual_rewards,
    make_env,
    random_policy,
    run_episode,
    steer,
)

from sagin.config import ConfigError, load_config
from sagin.env.swarm import EnvOptions, SwarmEnv
from sagin.phy.scenario import GBS

# --------------------------------------------------------------------------------------
# API, spaces, lifecycle
# --------------------------------------------------------------------------------------


def test_spaces_and_reset():
    env = make_env()
    sc = env.scenario
    assert env.num_agents == 5 and env.num_slots == 40
    np.testing.assert_array_equal(env.action_space.nvec, [8, sc.num_bs, len(sc.ma_shifts_m)])
    obs, info = env.reset(seed=0)
    assert info == {"slot": 0}
    assert set(obs) == {"local", "global"}
    for key in obs:
        assert obs[key].dtype == np.float32
        for row in obs[key]:
            assert env.observation_space[key].contains(row)
    assert env.action_masks().shape == (5, 8 + sc.num_bs + len(sc.ma_shifts_m))
    assert env.observation_space is env.observation_space and env.action_space is env.action_space
    ant = make_env(ma_mode="antenna")
    m = sc.config.ma.num_antennas
    np.testing.assert_array_equal(ant.action_space.nvec, [8, sc.num_bs] + [len(sc.ma_grid_m)] * m)


def test_step_before_reset_raises():
    env = make_env()
    with pytest.raises(RuntimeError):
        env.step(np.zeros((5, 3), np.int64))


def test_step_after_mission_end_raises_and_reset_restarts():
    env = make_env()
    policy = random_policy(1)
    run_episode(env, policy)  # also checks that one more step raises RuntimeError
    with pytest.raises(RuntimeError):
        env.step(policy(env))
    _, info = env.reset(seed=3)
    assert env.slot == 0 and info == {"slot": 0}
    np.testing.assert_array_equal(env.positions, env.scenario.starts_m)
    h = env.history()
    assert h["positions_m"].shape == (1, 5, 2) and h["links"].shape[0] == 0
    assert env.csi.total_acquisitions == 5  # counters restart with the mission
    run_episode(env, policy, seed=3)


@pytest.mark.parametrize("ma_mode", ["shift", "antenna"])
def test_random_episode_keeps_every_constraint(ma_mode):
    env = make_env(fast=FAST, ma_mode=ma_mode)
    run_episode(env, random_policy(7), seed=11)


def test_perfect_csi_acquisitions_count_one_per_uav_per_slot():
    """PerfectCSI counts one acquisition per agent per ``candidate_gains`` call: the env calls
    it at reset and once per step (the next slot's features), so U (n + 1) after step n."""
    env = make_env()
    env.reset(seed=0)
    assert env.csi.total_acquisitions == 5
    policy = random_policy(0)
    for n in range(1, 4):
        info = env.step(policy(env))[4]
        assert info["csi_acquisitions"] == 5 * (n + 1)
        np.testing.assert_array_equal(env.csi.acquisitions, n + 1)


def test_observation_features():
    """eq. uav_observation_feature: own state (position and goal normalized to the area,
    slack, remaining slots, last link one-hot, ...), the K_nb nearest neighbours within range
    (relative position / range, present flag) and the BS loads / capacity; the global state is
    every UAV's own state and the loads, the same row for every agent."""
    env = make_env("scenario.uav.count=8")
    sc, opt = env.scenario, env.options
    env.reset(seed=0)
    policy = steer(area_centre, random_policy(0))
    for _ in range(6):
        obs = env.step(policy(env))[0]
    u, b, nb = 8, sc.num_bs, opt.num_neighbors
    lo, hi = area_bounds(env)
    span = hi - lo
    p, g = env.positions, sc.goals_m
    local = obs["local"]
    d_state = 2 + 2 + 2 + (b + 1) + b * len(sc.ma_shifts_m) + len(sc.ma_shifts_m)
    assert local.shape == (u, d_state + 3 * nb + b)
    np.testing.assert_allclose(local[:, 0:2], (p - lo) / span, rtol=1e-6)
    np.testing.assert_allclose(local[:, 2:4], (g - lo) / span, rtol=1e-6)
    reach = (env.num_slots - env.slot) * env.step_m
    slack = (reach - np.linalg.norm(g - p, axis=1)) / reach
    np.testing.assert_allclose(local[:, 4], slack, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(local[:, 5], (env.num_slots - env.slot) / env.num_slots, rtol=1e-6)
    one_hot = np.zeros((u, b + 1))
    one_hot[np.arange(u), env.links + 1] = 1
    np.testing.assert_array_equal(local[:, 6 : 7 + b], one_hot)
    load = np.bincount(env.links[env.links >= 0], minlength=b) / sc.capacity
    np.testing.assert_allclose(local[:, -b:], np.broadcast_to(load, (u, b)), rtol=1e-6)
    ma = local[:, d_state - len(sc.ma_shifts_m) : d_state]  # one-hot of the executed shift
    assert np.all(ma.sum(axis=1) == 1)
    shift = sc.ma_shifts_m[np.argmax(ma, axis=1)]
    np.testing.assert_allclose(env.ma_positions, sc.ma_nominal_m[None] + shift[:, None], atol=1e-12)
    rng_m = sc.config.uav.communication_range_m
    neigh = local[:, d_state : d_state + 3 * nb].reshape(u, nb, 3)
    for i in range(u):
        d = np.linalg.norm(p - p[i], axis=1)
        d[i] = np.inf
        order = np.argsort(d, kind="stable")[:nb]
        present = d[order] <= rng_m
        np.testing.assert_array_equal(neigh[i, :, 2], present)
        want = np.where(present[:, None], (p[order] - p[i]) / rng_m, 0.0)
        np.testing.assert_allclose(neigh[i, :, :2], want, rtol=1e-5, atol=1e-7)
    assert neigh[..., 2].any() and not neigh[..., 2].all()  # both cases exercised
    glob = obs["global"]
    assert glob.shape == (u, u * d_state + b)
    np.testing.assert_array_equal(glob[0, : u * d_state].reshape(u, d_state), local[:, :d_state])
    np.testing.assert_allclose(glob[0, -b:], load, rtol=1e-6)


def test_single_uav_swarm():
    env = make_env("scenario.uav.count=1")
    run_episode(env, random_policy(0))


def test_single_uav_without_neighbours():
    env = make_env("scenario.uav.count=1", num_neighbors=0)
    run_episode(env, random_policy(0))


@pytest.mark.parametrize(
    "kwargs", [{"reward_beta": -0.1}, {"reward_beta": 1.5}, {"num_neighbors": -1}]
)
def test_env_options_are_validated(kwargs):
    with pytest.raises(ConfigError):
        EnvOptions(**kwargs)


# --------------------------------------------------------------------------------------
# CKM source
# --------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def ckm_env(tmp_path_factory) -> SwarmEnv:
    """A coarse map (50 m campaign, 10 m stored grid) of the quick scenario, cached in tmp."""
    cfg = load_config("quick", overrides=list(CHEAP))
    cfg = dataclasses.replace(
        cfg,
        ckm=dataclasses.replace(
            cfg.ckm,
            spacing_m=50.0,
            map_spacing_m=10.0,
            cache_dir=str(tmp_path_factory.mktemp("ckm")),
        ),
    )
    return SwarmEnv(cfg, EnvOptions(csi="ckm"))


def test_ckm_episode_keeps_constraints_and_acquires_no_csi(ckm_env):
    chk = run_episode(ckm_env, random_policy(5), seed=2)  # csi_acquisitions == 0 every slot
    assert all(i["csi_acquisitions"] == 0 for i in chk.infos)


def test_ckm_rewards_come_from_the_map_metrics_from_the_true_channel(ckm_env):
    """``true_metrics=True``: info is the true channel, the reward is not rebuilt from it;
    ``true_metrics=False``: info and reward come from the same (CKM) rates."""
    cfg = ckm_env.config
    env_t = SwarmEnv(cfg, EnvOptions(csi="ckm"), scenario=ckm_env.scenario, ckm=ckm_env.ckm)
    env_f = SwarmEnv(
        cfg, EnvOptions(csi="ckm", true_metrics=False), scenario=ckm_env.scenario, ckm=ckm_env.ckm
    )
    rebuilt_t, got_t = [], []
    for env, rebuilt, got in ((env_t, rebuilt_t, got_t), (env_f, [], [])):
        env.reset(seed=4)
        policy = random_policy(9)
        for _ in range(5):
            _, r, _, _, info = env.step(policy(env))
            ind = individual_rewards(env, info)
            hybrid = 0.5 * ind + 0.5 * ind.mean()
            if env is env_f:
                np.testing.assert_allclose(r, hybrid, rtol=1e-10, atol=1e-12)
            rebuilt.append(hybrid)
            got.append(r)
    assert not np.allclose(np.array(rebuilt_t), np.array(got_t))


# --------------------------------------------------------------------------------------
# Seeding
# --------------------------------------------------------------------------------------


def _record(env: SwarmEnv, seed: int, action_seed: int):
    obs0, _ = env.reset(seed=seed)
    policy = random_policy(action_seed)
    rec = [obs0]
    for _ in range(env.num_slots):
        obs, r, _, _, info = env.step(policy(env))
        numbers = {k: v for k, v in info.items() if k != "episode"}
        rec.append((obs, r, numbers))
    rec.append(info["episode"])
    rec.append(env.history())
    return rec


def _assert_equal_nested(a, b):
    if isinstance(a, dict):
        assert a.keys() == b.keys()
        for k in a:
            _assert_equal_nested(a[k], b[k])
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b)
        for x, y in zip(a, b, strict=True):
            _assert_equal_nested(x, y)
    else:
        np.testing.assert_array_equal(a, b)


def test_same_seed_same_actions_same_episode():
    env = make_env()
    first = _record(env, 21, 4)
    again = _record(env, 21, 4)  # the same env, reseeded
    fresh = _record(make_env(), 21, 4)  # a fresh env
    _assert_equal_nested(first, again)
    _assert_equal_nested(first, fresh)


def test_different_seeds_different_fast_fading():
    env = make_env()
    a = np.tile([0, GBS, 4], (5, 1))
    rewards = []
    for seed in (1, 2):
        env.reset(seed=seed)
        rewards.append(env.step(a)[1])
    assert not np.allclose(rewards[0], rewards[1])
