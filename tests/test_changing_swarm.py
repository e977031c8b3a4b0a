"""A changing swarm within a mission: UAVs that take off late or land early.

``scenario.mission.late_joiners`` and ``early_leavers`` (:mod:`sagin.env.roster`). Checked
independently of the environment's own counters: from the roster, the history and the
scenario, a UAV on the ground never moves, takes no BS slot, spends no energy, gets no reward
and no observation, the flying UAVs keep ``d_min`` among themselves, and the adapters (the
SB3 VecEnv, PettingZoo) show joining and leaving agents the way their users expect.
"""

from __future__ import annotations

import numpy as np
import pytest
from envcheck import make_env, segments
from pettingzoo.test import parallel_api_test

from sagin.config import ConfigError, load_config
from sagin.env.actions import slack_reserve_m
from sagin.env.missions import run_missions
from sagin.env.parallel import SwarmParallelEnv
from sagin.env.roster import draw_roster, full_roster, latest_join_slots
from sagin.env.swarm import EnvOptions, SwarmEnv
from sagin.env.vec import SwarmVecEnv
from sagin.phy.energy import propulsion_power_w

CHURN = ("scenario.mission.late_joiners=2", "scenario.mission.early_leavers=2")
"""2 of the quick profile's 5 UAVs take off late, 2 others land early."""


def _actions(env: SwarmEnv, rng: np.random.Generator) -> np.ndarray:
    """Random allowed sub-actions of the UAVs in the air; zeros for the others (any value
    will do: it is not executed)."""
    m = env.action_masks()
    out = np.zeros((env.num_agents, len(env.action_space.nvec)), np.int64)
    for u in np.flatnonzero(env.active):
        out[u] = [rng.choice(np.flatnonzero(m[u, s])) for s in segments(env)]
    return out


def _mission(env: SwarmEnv, seed: int):
    """One mission of random actions: per-slot (active, masks, obs before, rewards, info)."""
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    slots = []
    for _ in range(env.num_slots):
        active, masks = env.active.copy(), env.action_masks()
        nxt, rewards, _, _, info = env.step(_actions(env, rng))
        slots.append((active, masks, obs, rewards, info))
        obs = nxt
    return slots


# ---------------------------------------------------------------------- configuration


@pytest.mark.parametrize(
    ("overrides", "key"),
    [
        (["scenario.mission.late_joiners=-1"], "scenario.mission.late_joiners"),
        (["scenario.mission.early_leavers=-2"], "scenario.mission.early_leavers"),
        (
            ["scenario.mission.late_joiners=3", "scenario.mission.early_leavers=3"],
            "scenario.mission.late_joiners",
        ),
        (
            ["scenario.mission.late_joiners=1", "scenario.mission.collision_check=segment"],
            "scenario.mission.late_joiners",
        ),
    ],
)
def test_bad_settings_are_refused_naming_the_key(overrides, key):
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        load_config("quick", overrides=overrides)


def test_latest_join_slot_is_the_closed_form_of_the_heading_masks_condition():
    # |goal - start| + r <= (N - n) s  <=>  n <= N - (|goal - start| + r) / s
    starts = np.array([[0.0, 0.0], [0.0, 50.0], [0.0, 90.0]])
    goals = np.array([[450.0, 0.0], [300.0, 50.0], [795.0, 90.0]])
    n, s, r = 40, 20.0, slack_reserve_m(10.0)  # r = 12 m
    got = latest_join_slots(starts, goals, n, s, r)
    np.testing.assert_array_equal(got, [16, 24, -1])  # 40 - 23.1, 40 - 15.6; not even slot 0


def test_roster_draw_counts_ranges_and_seeding():
    cfg = load_config("quick", overrides=list(CHURN))
    env = SwarmEnv(cfg, EnvOptions(csi="perfect"))
    sc, n = env.scenario, env.num_slots
    latest = latest_join_slots(sc.starts_m, sc.goals_m, n, env.step_m, env.dynamics.slack_reserve_m)
    seen_join, seen_leave = set(), set()
    for seed in range(30):
        env.reset(seed=seed)
        r = env.roster
        joiners, leavers = np.flatnonzero(r.join > 0), np.flatnonzero(r.leave < n)
        assert len(joiners) == 2 and len(leavers) == 2 and not set(joiners) & set(leavers)
        assert np.all((r.join[joiners] >= 1) & (r.join[joiners] <= latest[joiners]))
        assert np.all((r.leave[leavers] >= 1) & (r.leave[leavers] <= n - 1))
        seen_join |= set(r.join[joiners].tolist())
        seen_leave |= set(r.leave[leavers].tolist())
        env.reset(seed=seed)
        np.testing.assert_array_equal(env.roster.join, r.join)  # a function of the seed
    assert len(seen_join) > 5 and len(seen_leave) > 10  # the slots are drawn, not fixed

    rng = np.random.default_rng(0)
    assert not draw_roster(
        rng, load_config("quick").scenario.mission, sc.starts_m, sc.goals_m, env.step_m, 12.0
    ).changes
    assert not full_roster(5, 40).changes


def test_too_many_late_joiners_for_the_layout_is_a_clear_error():
    # 40 slots of 20 m: a 450 m line leaves 16 slots to wait; with 23 slots it leaves none.
    cfg = load_config(
        "quick", overrides=["scenario.mission.late_joiners=1", "scenario.mission.num_slots=23"]
    )
    env = SwarmEnv(cfg, EnvOptions(csi="perfect"))
    with pytest.raises(ConfigError, match=r"scenario\.mission\.late_joiners"):
        env.reset(seed=0)


# ---------------------------------------------------------------------- the mission


@pytest.fixture(scope="module")
def churn_mission():
    env = make_env(*CHURN, reward_beta=0.5)
    slots = _mission(env, seed=4)
    return env, slots


def test_a_uav_on_the_ground_stays_takes_no_slot_spends_nothing_and_sees_nothing(churn_mission):
    env, slots = churn_mission
    r, h = env.roster, env.history()
    pos, links = h["positions_m"], h["links"]  # (N+1, U, 2), (N, U)
    sc = env.scenario
    for n, (active, masks, obs, rewards, info) in enumerate(slots):
        ground = ~r.active(n)
        np.testing.assert_array_equal(active, ~ground)
        assert not masks[ground].any() and masks[~ground].any(axis=1).all()
        assert np.all(links[n, ground] == -1)
        np.testing.assert_array_equal(pos[n + 1, ground], pos[n, ground])  # no move
        assert np.all(info["energy_j"][ground] == 0) and np.all(info["secrecy_bits"][ground] == 0)
        assert np.all(rewards[ground] == 0)
        assert not obs["local"][ground].any()
        d_state = env.observer.state_dim
        blocks = obs["global"][0, : env.num_agents * d_state].reshape(env.num_agents, d_state)
        assert not blocks[ground].any() and blocks[~ground].any(axis=1).all()
        # d_min at the slot instant n + 1 among the UAVs in the air then: those that flew
        # slot n (one that lands, until it is down) and those that take off there
        air = r.active(n) | (r.active(n + 1) if n + 1 < env.num_slots else False)
        p = pos[n + 1, air]
        d = np.linalg.norm(p[:, None] - p[None], axis=-1) + np.eye(len(p)) * 1e9
        assert d.min(initial=np.inf) >= sc.config.uav.min_separation_m - 1e-6
        assert sum(info["violations"].values()) == 0
    # a late joiner waits at its start; an early leaver stays where it landed
    for u in np.flatnonzero(r.join > 0):
        np.testing.assert_array_equal(
            pos[: r.join[u] + 1, u], np.broadcast_to(sc.starts_m[u], (r.join[u] + 1, 2))
        )
        np.testing.assert_allclose(pos[-1, u], sc.goals_m[u], atol=1e-9)  # and still arrives
    for u in np.flatnonzero(r.leave < env.num_slots):
        assert np.all(pos[r.leave[u] :, u] == pos[r.leave[u], u])
    # every slot in the air is a full step (the landing on the goal at most one)
    step = np.linalg.norm(np.diff(pos, axis=0), axis=-1)  # (N, U)
    air = np.stack([r.active(n) for n in range(env.num_slots)])
    body = air.copy()
    body[-1] = False
    np.testing.assert_allclose(step[body], env.step_m, rtol=1e-9)


def test_energy_see_rewards_and_acquisitions_count_the_uavs_in_the_air(churn_mission):
    env, slots = churn_mission
    r, h = env.roster, env.history()
    u_cfg, dt = env.scenario.config.uav, env.scenario.config.mission.slot_s
    speed = np.linalg.norm(np.diff(h["positions_m"], axis=0), axis=-1) / dt  # (N, U)
    air = np.stack([r.active(n) for n in range(env.num_slots)])
    joules = np.where(air, propulsion_power_w(speed, u_cfg.propulsion) * dt, 0.0)
    bits = np.stack([s[4]["secrecy_bits"] for s in slots])
    ep = slots[-1][4]["episode"]
    np.testing.assert_allclose(ep["energy_j_total"], joules.sum(), rtol=1e-12)
    np.testing.assert_allclose(ep["see_swarm_bpj"], bits.sum() / joules.sum(), rtol=1e-12)
    # the hybrid reward's team term is the mean over the UAVs in the air (beta = 0.5)
    see_ref = u_cfg.bandwidth_hz / float(propulsion_power_w(u_cfg.speed_mps, u_cfg.propulsion))
    for _n, (active, _, _, rewards, info) in enumerate(slots):
        ind = info["see_per_uav_bpj"][active] / see_ref
        np.testing.assert_allclose(rewards[active], 0.5 * ind + 0.5 * ind.mean(), rtol=1e-9)
    # one acquisition per UAV in the air at each slot instant it observes, and at the end
    expected = air.sum() + air[-1].sum()
    assert ep["csi_acquisitions"] == expected


def test_a_joiner_waits_while_its_start_is_occupied():
    env = make_env(*CHURN)
    env.reset(seed=4)
    r = env.roster
    u = int(np.flatnonzero(r.join > 0)[0])
    other = int(np.flatnonzero((r.join == 0) & (r.leave == env.num_slots))[0])
    start = env.scenario.starts_m[u]
    join = int(r.join[u])
    env.slot = join  # the instant u is due to take off, with `other` 1 m from its start
    env.positions = env.positions.copy()
    env.positions[other] = start + np.array([1.0, 0.0])
    env._hold_joiners_on_an_occupied_start()
    assert r.join[u] == join + 1 and not r.active(join)[u]
    env.slot = join + 1  # the start is clear now: u takes off
    env.positions[other] = start + np.array([50.0, 0.0])
    env._hold_joiners_on_an_occupied_start()
    assert r.join[u] == join + 1 and r.active(join + 1)[u]
    latest = int(env._latest_join[u])  # at its last slot it goes, occupied or not
    r.join[u] = env.slot = latest
    env.positions[other] = start + np.array([1.0, 0.0])
    env._hold_joiners_on_an_occupied_start()
    assert r.join[u] == latest


def test_the_default_swarm_is_untouched_by_the_roster():
    env = make_env()
    env.reset(seed=0)
    assert not env.roster.changes and env.active.all() and env._state().active is None


def test_ao_flies_a_changing_swarm_within_the_constraints():
    from sagin.baselines.ao import AO_VARIANTS, AOPolicy

    cfg = load_config(
        "quick",
        overrides=[
            *CHURN,
            "scenario.channel.num_realizations=1",
            "ao.restarts=1",
            "ao.iterations=1",
        ],
    )
    variant = AO_VARIANTS["ao-joint-csi"]
    env = SwarmEnv(cfg, variant.options)
    res = run_missions(env, AOPolicy(env, variant, cfg.ao), seeds=[3])
    assert np.isfinite(res.see_bpj).all() and res.see_bpj[0] > 0
    assert res.episodes[0]["arrival_error_m"] < 1e-6  # every UAV that flies to the end lands
    r, links = env.roster, res.first_history["links"]
    air = np.stack([r.active(n) for n in range(env.num_slots)])
    assert np.all(links[~air] == -1) and np.any(links[air] >= 0)


# ---------------------------------------------------------------------- the adapters


def test_vecenv_ends_a_landing_uavs_episode_and_keeps_its_width():
    cfg = load_config("quick", overrides=[*CHURN, "scenario.channel.num_realizations=1"])
    vec = SwarmVecEnv(cfg, EnvOptions(csi="perfect"))
    vec.seed(4)
    vec.reset()
    roster = vec.swarm.roster
    rng = np.random.default_rng(0)
    ended = np.zeros(vec.num_envs, bool)
    for n in range(vec.swarm.num_slots):
        _, _rewards, dones, infos = vec.step(_actions(vec.swarm, rng))
        if n == vec.swarm.num_slots - 1:
            assert dones.all()
            break
        landing = (roster.leave == n + 1) & (roster.leave < vec.swarm.num_slots)
        np.testing.assert_array_equal(dones, landing)
        for i in np.flatnonzero(dones):
            assert infos[i]["TimeLimit.truncated"] is False  # terminated: no bootstrap
            assert not infos[i]["terminal_observation"]["local"].any()
            ended[i] = True
    assert ended.sum() == 2
    flown = np.minimum(roster.leave, vec.swarm.num_slots) - roster.join
    assert [i["episode"]["l"] for i in infos] == flown.tolist()


def test_pettingzoo_agents_join_and_leave_and_pass_the_api_test():
    cfg = load_config("quick", overrides=[*CHURN, "scenario.channel.num_realizations=1"])
    env = SwarmParallelEnv(cfg, EnvOptions(csi="perfect"))
    parallel_api_test(env, num_cycles=45)
    obs, _ = env.reset(seed=4)
    r = env.swarm.roster
    assert env.agents == [f"uav_{u}" for u in np.flatnonzero(r.active(0))]
    for n in range(env.swarm.num_slots):
        acting = list(env.agents)
        actions = {a: env.action_space(a).sample() for a in acting}
        obs, rew, term, _trunc, _ = env.step(actions)
        for u in np.flatnonzero(r.leave == n + 1):
            if r.leave[u] < env.swarm.num_slots:
                assert term[f"uav_{u}"] and f"uav_{u}" not in env.agents
        for u in np.flatnonzero(r.join == n + 1):
            a = f"uav_{u}"
            assert a in env.agents and a in obs and rew[a] == 0.0 and not term[a]
    assert env.agents == []


def test_mappo_trains_on_a_changing_swarm_and_leaves_the_ground_samples_out():
    from policies.factory import make_model
    from policies.mappo import active_samples

    cfg = load_config(
        "quick", overrides=[*CHURN, "scenario.channel.num_realizations=1", "train.n_epochs=1"]
    )
    vec = SwarmVecEnv(cfg, EnvOptions(csi="perfect"))
    model = make_model("mappo", vec, cfg, seed=0, device="cpu")
    model.learn(2 * vec.num_envs * vec.swarm.num_slots)
    active = active_samples(model.rollout_buffer.action_masks)
    assert active is not None and 0 < active.mean() < 1
    for key in ("train/value_loss", "train/policy_gradient_loss"):
        assert np.isfinite(model.logger.name_to_value[key]), key


def test_maddpg_refuses_a_changing_swarm_naming_the_keys():
    from policies.factory import make_model

    cfg = load_config("quick", overrides=[*CHURN, "scenario.channel.num_realizations=1"])
    with pytest.raises(ConfigError, match=r"scenario\.mission\.late_joiners"):
        make_model("maddpg", SwarmVecEnv(cfg, EnvOptions(csi="perfect")), cfg, device="cpu")


def test_the_last_instant_keeps_the_uavs_that_flew_and_a_landed_uav_frees_its_slot():
    env = make_env(*CHURN)
    slots = _mission(env, seed=0)
    r = env.roster
    # after the last slot the UAVs that flew it observe and are checked, on their goals
    np.testing.assert_array_equal(env.active, r.leave == env.num_slots)
    last_obs = env._obs()
    assert last_obs["local"][env.active].any(axis=1).all()
    h = env.history()
    for n in range(env.num_slots - 1):
        landed = (r.leave <= n + 1) & (r.leave < env.num_slots)
        # the next slot's loads (what the masks and the observation read) count no landed UAV
        served = np.where(landed, -1, h["links"][n])
        load = np.bincount(served[served >= 0], minlength=env.scenario.num_bs)
        loads = slots[n + 1][2]["local"][slots[n + 1][0]][:, -env.scenario.num_bs :]
        np.testing.assert_allclose(
            loads, np.broadcast_to(load / env.scenario.capacity, loads.shape), rtol=1e-6
        )


def test_team_heads_bc_and_the_bound_refuse_or_skip_the_ground():
    from policies.factory import make_model
    from policies.imitation import collect_demonstrations
    from sagin.baselines.bound.missions import mission_bound

    cfg = load_config(
        "quick", overrides=[*CHURN, "scenario.channel.num_realizations=1", "train.team_heads=true"]
    )
    vec = SwarmVecEnv(cfg, EnvOptions(csi="perfect"))
    with pytest.raises(ConfigError, match=r"train\.team_heads"):
        make_model("mappo", vec, cfg, device="cpu")
    env = vec.swarm
    teacher = lambda obs, m: _actions(env, np.random.default_rng(0))  # noqa: E731
    demos = collect_demonstrations(env, teacher, [4], gamma=0.99)
    assert demos.masks.any(axis=1).all()  # no row of a UAV on the ground
    air = sum(int(env.roster.active(n).sum()) for n in range(env.num_slots))
    assert len(demos.masks) == air
    with pytest.raises(ConfigError, match=r"late_joiners"):
        mission_bound(env, teacher, [0])


def test_the_centralized_critic_pools_only_the_uavs_present():
    import torch as th

    from policies.extractors import CentralCriticExtractor

    env = make_env(*CHURN)
    obs, _ = env.reset(seed=4)
    ext = CentralCriticExtractor(env.observation_space, env.num_agents, env.scenario.num_bs)
    u, d = env.num_agents, env.observer.state_dim
    states = th.as_tensor(obs["global"][:1, : u * d])
    blocks = states.reshape(u, d)
    present = blocks.ne(0).any(dim=1)
    assert 0 < int(present.sum()) < u  # late joiners are absent at slot 0
    with th.no_grad():
        pooled = ext.pool(states)[0]
        expected = ext.encoder(blocks[present]).mean(dim=0)
        th.testing.assert_close(pooled, expected)
        full = th.randn(3, u * d)  # every UAV present: the plain mean, as before
        th.testing.assert_close(ext.pool(full), ext.encoder(full.reshape(3, u, d)).mean(dim=1))
