"""The swarm's adapters: PettingZoo ParallelEnv and SB3 VecEnv, checked by their own tools.

All tests use the ``quick`` profile (U = 5 UAVs, N = 40 slots) with perfect CSI, except one
that builds a coarse channel knowledge map in a temporary cache (a few seconds). Random
policies draw only allowed sub-actions, and the simulator refuses any other
(``invalid_action="raise"``), so every test also checks the masks.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Any

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test, parallel_seed_test
from sb3_contrib import MaskablePPO
from sb3_contrib.common.maskable.utils import get_action_masks, is_masking_supported
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import VecMonitor

from sagin.config import Config, load_config
from sagin.env import EnvOptions, SwarmEnv
from sagin.env.actions import InvalidActionError, random_masked_actions
from sagin.env.parallel import PER_UAV_INFO_KEYS, SwarmParallelEnv, parallel_env, split_info
from sagin.env.vec import SwarmVecEnv
from sagin.phy.scenario import Scenario, build_scenario

PERFECT = EnvOptions(csi="perfect")


@pytest.fixture(scope="module")
def cfg() -> Config:
    return load_config("quick")


@pytest.fixture(scope="module")
def quick_scenario(cfg: Config) -> Scenario:
    return build_scenario(cfg.scenario)


@pytest.fixture
def vec(cfg: Config, quick_scenario: Scenario) -> SwarmVecEnv:
    return SwarmVecEnv(cfg, PERFECT, scenario=quick_scenario)


def assert_obs_equal(a: dict[str, np.ndarray], b: dict[str, np.ndarray]) -> None:
    assert a.keys() == b.keys()
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)


# --------------------------------------------------------------------------------------
# PettingZoo
# --------------------------------------------------------------------------------------


def test_parallel_api(cfg, quick_scenario):
    env = SwarmParallelEnv(cfg, PERFECT, scenario=quick_scenario)
    # Longer than a mission, so both episodes of the checker end by truncation.
    parallel_api_test(env, num_cycles=cfg.scenario.mission.num_slots + 5)
    assert env.agents == []


def test_parallel_seed_with_default_options(cfg, quick_scenario):
    # The checker samples without masks; the action spaces sample within the current mask, so
    # the default invalid_action="raise" holds (no action is resolved or refused).
    parallel_seed_test(
        functools.partial(parallel_env, cfg, PERFECT, quick_scenario),
        num_cycles=cfg.scenario.mission.num_slots,
    )
    assert PERFECT.invalid_action == "raise"


def test_unmasked_sample_draws_allowed_actions_and_explicit_masks_still_rule(cfg, quick_scenario):
    env = parallel_env(cfg, PERFECT, quick_scenario)
    space = env.action_space("uav_0")
    space.sample()  # before reset: unmasked, no error
    env.reset(seed=3)
    nvec = env.swarm.action_space.nvec
    offsets = np.concatenate([[0], np.cumsum(nvec)[:-1]])
    space.seed(0)
    for _ in range(50):
        a = space.sample()
        assert env.action_masks()["uav_0"][offsets + a].all()
    only_first = tuple(np.eye(1, int(n), 0, dtype=np.int8)[0] for n in nvec)
    np.testing.assert_array_equal(space.sample(only_first), np.zeros(len(nvec)))


def test_parallel_spaces_obs_and_masks(cfg, quick_scenario):
    env = parallel_env(cfg, PERFECT, quick_scenario)
    u = env.swarm.num_agents
    nvec = env.swarm.action_space.nvec
    assert env.possible_agents == [f"uav_{i}" for i in range(u)]
    for agent in env.possible_agents:
        assert env.observation_space(agent) is env.observation_space(agent)
        assert env.action_space(agent) is env.action_space(agent)
        np.testing.assert_array_equal(env.action_space(agent).nvec, nvec)
    # One object per agent: seeding one agent's space leaves the others' alone.
    assert env.action_space("uav_0") is not env.action_space("uav_1")
    assert env.observation_space("uav_0") is not env.observation_space("uav_1")

    rng = np.random.default_rng(0)
    obs, infos = env.reset(seed=1)
    assert set(infos) == set(env.possible_agents)
    truncations = dict.fromkeys(env.agents, False)
    while env.agents:
        assert not any(truncations.values())
        swarm_obs = env.swarm._obs()
        flat = env.action_masks()
        for i, agent in enumerate(env.agents):
            o = obs[agent]
            assert env.observation_space(agent).contains(o), agent
            mask = o["action_mask"]
            assert [m.size for m in mask] == nvec.tolist()
            assert all(m.dtype == np.int8 and m.any() for m in mask), agent
            np.testing.assert_array_equal(np.concatenate(mask).astype(bool), flat[agent])
            assert flat[agent].shape == (int(nvec.sum()),)
            for k in ("local", "global"):
                np.testing.assert_array_equal(o["observation"][k], swarm_obs[k][i])
        state = env.state()
        assert env.state_space.contains(state)
        np.testing.assert_array_equal(state, obs["uav_0"]["observation"]["global"])
        actions = {
            agent: env.action_space(agent).sample(mask=obs[agent]["action_mask"])
            for agent in env.agents
        }
        if rng.random() < 0.5:  # sb3-contrib's flattened masks describe the same set
            joint = random_masked_actions(env.swarm.action_masks(), nvec, rng)
            actions = dict(zip(env.agents, joint, strict=True))
        obs, rewards, terminations, truncations, infos = env.step(actions)
        assert all(isinstance(r, float) for r in rewards.values())
        assert not any(terminations.values())
    assert all(truncations.values()) and len(truncations) == u
    assert env.agents == []
    assert "episode" in infos["uav_0"]
    with pytest.raises(RuntimeError, match="reset"):
        env.step({})


def test_parallel_action_errors(cfg, quick_scenario):
    env = parallel_env(cfg, PERFECT, quick_scenario)
    obs, _ = env.reset(seed=0)
    actions = {a: env.action_space(a).sample(mask=obs[a]["action_mask"]) for a in env.agents}
    with pytest.raises(KeyError, match="uav_3"):
        env.step({a: v for a, v in actions.items() if a != "uav_3"})
    with pytest.raises(KeyError, match="uav_9"):
        env.step({**actions, "uav_9": actions["uav_0"]})
    with pytest.raises(InvalidActionError, match="uav_2"):
        env.step({**actions, "uav_2": actions["uav_2"][:2]})
    assert env.swarm.slot == 0  # nothing was executed
    with pytest.raises(ValueError, match="render_mode"):
        parallel_env(cfg, PERFECT, quick_scenario, render_mode="human")


def test_split_info(cfg, quick_scenario):
    swarm = SwarmEnv(cfg, PERFECT, scenario=quick_scenario)
    u = swarm.num_agents
    swarm.reset(seed=0)
    rng = np.random.default_rng(0)
    _, _, _, _, info = swarm.step(
        random_masked_actions(swarm.action_masks(), swarm.action_space.nvec, rng)
    )
    # Every (U,) array of the simulator's info is split: a new one must join the list.
    per_uav = {k for k, v in info.items() if isinstance(v, np.ndarray) and v.shape == (u,)}
    assert per_uav == set(PER_UAV_INFO_KEYS)
    agents = split_info(info, u)
    assert len(agents) == u
    for i, a in enumerate(agents):
        for k in PER_UAV_INFO_KEYS:
            assert a[k] == info[k][i]
        assert a["see_swarm_bpj"] == info["see_swarm_bpj"]
        assert a["violations"] == info["violations"]


# --------------------------------------------------------------------------------------
# SB3 VecEnv
# --------------------------------------------------------------------------------------


def test_vec_spaces_and_access(vec):
    u = vec.swarm.num_agents
    nvec = vec.action_space.nvec
    width = int(nvec.sum())
    assert vec.num_envs == u
    assert vec.observation_space is vec.swarm.observation_space
    assert vec.action_space is vec.swarm.action_space
    assert vec.seed(11) == [11] * u
    obs = vec.reset()
    assert vec.mission_seed == 11 and vec.reset_infos[0]["seed"] == 11
    assert len(vec.reset_infos) == u
    for k, space in vec.observation_space.spaces.items():
        assert obs[k].shape == (u, *space.shape) and obs[k].dtype == np.float32
        assert all(space.contains(row) for row in obs[k])

    masks = vec.env_method("action_masks")
    assert isinstance(masks, list) and len(masks) == u
    assert np.stack(masks).shape == (u, width) and np.stack(masks).dtype == np.bool_
    assert is_masking_supported(vec) and vec.has_attr("action_masks")
    assert not vec.has_attr("no_such_attribute")
    np.testing.assert_array_equal(get_action_masks(vec), vec.action_masks())
    for seg in np.split(get_action_masks(vec), np.cumsum(nvec)[:-1], axis=1):
        assert seg.any(axis=1).all()  # no all-false dimension
    np.testing.assert_array_equal(vec.env_method("action_masks", indices=[3, 1])[0], masks[3])
    assert len(vec.env_method("action_masks", indices=2)) == 1

    assert vec.get_attr("num_slots") == [vec.swarm.num_slots] * u
    assert vec.get_attr("num_slots", indices=[0, 4]) == [vec.swarm.num_slots] * 2
    assert vec.get_attr("render_mode") == [None] * u
    assert vec.env_method("constraint_violations", indices=[1])[0]["collision"] == 0
    vec.set_attr("see_ref_bpj", vec.swarm.see_ref_bpj)
    with pytest.raises(ValueError, match="share"):
        vec.set_attr("see_ref_bpj", 1.0, indices=[0])
    with pytest.raises(IndexError):
        vec.get_attr("num_slots", indices=[u])
    assert vec.env_is_wrapped(Monitor) == [False] * u
    assert vec.env_is_wrapped(Monitor, indices=[0, 1]) == [False, False]
    with pytest.warns(UserWarning, match="render_mode"):
        assert vec.render() is None
    vec.close()


def test_vec_episode(vec, cfg, quick_scenario):
    """One mission through the VecEnv against a bare SwarmEnv in lockstep."""
    u, n = vec.swarm.num_agents, vec.swarm.num_slots
    nvec = vec.action_space.nvec
    ref = SwarmEnv(cfg, PERFECT, scenario=quick_scenario)
    rng = np.random.default_rng(5)
    vec.seed(21)
    assert vec.last_mission == {}
    obs = vec.reset()
    ref_obs, _ = ref.reset(seed=21)
    assert_obs_equal(obs, ref_obs)
    returns = np.zeros(u)
    for step in range(n):
        masks = get_action_masks(vec)
        np.testing.assert_array_equal(masks, ref.action_masks())
        actions = random_masked_actions(masks, nvec, rng)
        obs, rewards, dones, infos = vec.step(actions)
        ref_obs, ref_rewards, _, truncated, ref_info = ref.step(actions)
        assert rewards.shape == (u,) and rewards.dtype == np.float32
        assert dones.shape == (u,) and dones.dtype == np.bool_
        np.testing.assert_allclose(rewards, ref_rewards, rtol=1e-6)
        returns += ref_rewards
        assert len(infos) == u
        for i, info in enumerate(infos):
            assert info["see_swarm_bpj"] == ref_info["see_swarm_bpj"]
            assert info["secrecy_rate_bps_hz"] == ref_info["secrecy_rate_bps_hz"][i]
            assert info["violations"] == ref_info["violations"]
            assert all(v == 0 for v in info["violations"].values())
        if step < n - 1:
            assert not dones.any() and not truncated
            assert not any("terminal_observation" in i or "episode" in i for i in infos)
            assert not any(i["TimeLimit.truncated"] for i in infos)
            assert_obs_equal(obs, ref_obs)
    assert dones.all() and truncated
    for i, info in enumerate(infos):
        assert info["TimeLimit.truncated"] is True
        assert_obs_equal(info["terminal_observation"], {k: v[i] for k, v in ref_obs.items()})
        ep = info["episode"]
        assert ep["l"] == n and ep["r"] == pytest.approx(returns[i])
        assert ep["see_swarm_bpj"] == ref_info["episode"]["see_swarm_bpj"]
        assert ep["see_per_uav_bpj"] == ref_info["episode"]["see_per_uav_bpj"][i]
    history = ref.history()
    assert vec.last_mission.keys() == history.keys()
    for k, v in history.items():
        np.testing.assert_array_equal(vec.last_mission[k], v, err_msg=k)
    assert vec.last_mission["positions_m"].shape == (n + 1, u, 2)
    # Auto-reset: the next mission, seeded by the next seed of the sequence.
    assert vec.mission_seed == 22 and vec.reset_infos[0]["seed"] == 22
    ref_obs, _ = ref.reset(seed=22)
    assert_obs_equal(obs, ref_obs)
    for _ in range(3):  # the fading follows seed 22 too, not the old generator
        actions = random_masked_actions(get_action_masks(vec), nvec, rng)
        obs, rewards, _, _ = vec.step(actions)
        ref_obs, ref_rewards, *_ = ref.step(actions)
        np.testing.assert_allclose(rewards, ref_rewards, rtol=1e-6)
        assert_obs_equal(obs, ref_obs)


def _rollout(vec: SwarmVecEnv, seed: int, steps: int) -> tuple[list[Any], np.ndarray]:
    rng = np.random.default_rng(123)  # the same policy for every call
    vec.seed(seed)
    obs = [vec.reset()]
    rewards = []
    for _ in range(steps):
        actions = random_masked_actions(vec.action_masks(), vec.action_space.nvec, rng)
        o, r, _, _ = vec.step(actions)
        obs.append(o)
        rewards.append(r)
    return obs, np.array(rewards)


def test_vec_deterministic(cfg, quick_scenario):
    steps = 12
    obs1, rew1 = _rollout(SwarmVecEnv(cfg, PERFECT, scenario=quick_scenario), 7, steps)
    obs2, rew2 = _rollout(SwarmVecEnv(cfg, PERFECT, scenario=quick_scenario), 7, steps)
    np.testing.assert_array_equal(rew1, rew2)
    for a, b in zip(obs1, obs2, strict=True):
        assert_obs_equal(a, b)
    _, rew3 = _rollout(SwarmVecEnv(cfg, PERFECT, scenario=quick_scenario), 8, steps)
    assert not np.array_equal(rew1, rew3)  # the seed matters (fast fading)


def test_vec_ckm(cfg, tmp_path):
    """The VecEnv over the channel knowledge map (a coarse one, built in a temporary cache)."""
    ckm_cfg = dataclasses.replace(
        cfg.ckm, spacing_m=50.0, map_spacing_m=10.0, cache_dir=str(tmp_path)
    )
    vec = SwarmVecEnv(dataclasses.replace(cfg, ckm=ckm_cfg), EnvOptions(csi="ckm"))
    vec.seed(0)
    obs = vec.reset()
    rng = np.random.default_rng(0)
    for _ in range(3):
        actions = random_masked_actions(vec.action_masks(), vec.action_space.nvec, rng)
        obs, rewards, dones, infos = vec.step(actions)
        assert np.all(np.isfinite(rewards)) and not dones.any()
    for k, space in vec.observation_space.spaces.items():
        assert all(space.contains(row) for row in obs[k])
    assert vec.swarm.ckm is not None
    assert infos[0]["csi_acquisitions"] == 0  # the map needs no pilots; perfect CSI counts them


def test_maskable_ppo(vec):
    """sb3-contrib's MaskablePPO trains on the VecEnv (wrapped in SB3's VecMonitor)."""
    u, n = vec.swarm.num_agents, vec.swarm.num_slots
    env = VecMonitor(vec)
    assert is_masking_supported(env)
    model = MaskablePPO(
        "MultiInputPolicy",
        env,
        n_steps=n,  # one mission per update
        batch_size=n * u // 2,
        n_epochs=1,
        seed=0,
        device="cpu",
    )
    model.learn(total_timesteps=2 * n * u)
    assert model.num_timesteps == 2 * n * u
    assert model._n_updates == 2
    assert len(model.ep_info_buffer) == 2 * u
    assert all(ep["l"] == n for ep in model.ep_info_buffer)

    obs = env.reset()
    for _ in range(n):  # the landing slot (one heading allowed) included
        masks = get_action_masks(env)
        actions, _ = model.predict(obs, action_masks=masks, deterministic=True)
        offsets = np.concatenate([[0], np.cumsum(vec.action_space.nvec)[:-1]])
        assert masks[np.arange(u)[:, None], offsets[None] + actions].all()
        obs, _, dones, _ = env.step(actions)
    assert dones.all()


def test_flat_masks_and_flat_infos_for_other_libraries(cfg, quick_scenario):
    env = parallel_env(cfg, PERFECT, quick_scenario, mask_format="flat", flat_infos=True)
    parallel_api_test(env, num_cycles=3)
    obs, infos = env.reset(seed=2)
    nvec = env.swarm.action_space.nvec
    mask = obs["uav_0"]["action_mask"]
    assert mask.shape == (int(nvec.sum()),) and mask.dtype == np.int8
    np.testing.assert_array_equal(mask.astype(bool), env.action_masks()["uav_0"])
    _, _, _, _, infos = env.step({a: env.action_space(a).sample() for a in env.agents})
    info = infos["uav_0"]
    assert info and all(isinstance(v, float) for v in info.values())
    assert "overrides/collision" in info and "see_swarm_bpj" in info
    with pytest.raises(ValueError, match="mask_format"):
        parallel_env(cfg, PERFECT, quick_scenario, mask_format="ragged")  # type: ignore[arg-type]
