"""SwarmEnv's reward (eq. reward_sec, the hybrid reward) and the ablation variants.

Constraints are checked independently of the environment's own counters (see ``envcheck.py``).
"""

from __future__ import annotations

import numpy as np
import pytest

# pytest puts tests/ on sys.path (rootdir conftest, no package).
from envcheck import (
    CHEAP,
    FAST,
    individual_rewards,
    make_env,
    random_policy,
    run_episode,
    segments,
)

from sagin.config import ConfigError
from sagin.env.swarm import SwarmEnv
from sagin.phy.energy import propulsion_power_w
from sagin.phy.scenario import GBS

# --------------------------------------------------------------------------------------
# Reward (eq. reward_sec and the hybrid reward)
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("beta", [0.5, 1.0, 0.0, 0.2])
def test_hybrid_reward_formula(beta):
    """r_u = beta r_ind_u + (1 - beta) mean_v r_ind_v, r_ind rebuilt from the true SEE."""
    env = make_env(fast=FAST if beta == 0.5 else CHEAP, reward_beta=beta)
    env.reset(seed=3)
    policy = random_policy(3)
    spread = 0.0
    for _ in range(6):
        _, r, _, _, info = env.step(policy(env))
        ind = individual_rewards(env, info)
        np.testing.assert_allclose(r, beta * ind + (1 - beta) * ind.mean(), rtol=1e-10, atol=1e-12)
        spread = max(spread, float(np.ptp(ind)))
    assert spread > 0  # the test could tell beta apart


def test_two_uavs_hybrid_reward():
    """U = 2, beta = 0.5: r_0 = 0.75 r_ind_0 + 0.25 r_ind_1 and symmetrically."""
    env = make_env("scenario.uav.count=2", fast=FAST)
    env.reset(seed=5)
    policy = random_policy(5)
    distinct = False
    for _ in range(8):
        _, r, _, _, info = env.step(policy(env))
        i0, i1 = individual_rewards(env, info)
        assert r[0] == pytest.approx(0.75 * i0 + 0.25 * i1, rel=1e-10, abs=1e-12)
        assert r[1] == pytest.approx(0.25 * i0 + 0.75 * i1, rel=1e-10, abs=1e-12)
        distinct |= not np.isclose(i0, i1)
    assert distinct


def test_individual_reward_is_see_over_cruise_reference():
    """beta = 1 (RB ablation): r_u = SEE_u P(v) / B, so a served UAV at cruise with 1 bit/s/Hz
    gets exactly 1 and an unserved one 0."""
    env = make_env("scenario.gbs.capacity=1", reward_beta=1.0, link="gbs")
    env.reset(seed=0)
    _, r, _, _, info = env.step(np.tile([0, GBS, 4], (5, 1)))
    rate, power = info["secrecy_rate_bps_hz"], info["power_w"]
    cruise = float(propulsion_power_w(20.0, env.scenario.config.uav.propulsion))
    assert 1e6 / cruise == pytest.approx(5608, abs=1)  # SEE_ref of MODEL.md
    np.testing.assert_allclose(r, rate * cruise / power, rtol=1e-12)
    assert np.sum(env.links == GBS) == 1 and np.all(r[env.links < 0] == 0)


# --------------------------------------------------------------------------------------
# Ablation variants
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("ma_mode", ["shift", "antenna"])
def test_fixed_ma_stays_nominal(ma_mode):
    env = make_env(ma="fixed", ma_mode=ma_mode)
    chk = run_episode(env, random_policy(4), seed=4)
    nominal = env.scenario.ma_nominal_m
    for ma in chk.ma:
        np.testing.assert_array_equal(ma, np.broadcast_to(nominal, ma.shape))
    env.reset(seed=0)
    for s in segments(env)[2:]:
        assert np.all(env.action_masks()[:, s].sum(axis=1) == 1)


def test_straight_trajectory_stays_on_the_start_goal_line():
    """NoTra (MODEL.md): the exact goal direction every slot at the constant speed; once there it
    overshoots (by < v delta_D, covered by the edge margin) and returns along the same line,
    landing on the goal at slot N. The heading is ignored: one valid placeholder (index 0)."""
    env = make_env(trajectory="straight")
    chk = run_episode(env, random_policy(6))
    sc = env.scenario
    p = np.array(chk.positions)
    line = sc.goals_m - sc.starts_m
    rel = p - sc.starts_m[None]
    cross = rel[..., 0] * line[None, :, 1] - rel[..., 1] * line[None, :, 0]
    np.testing.assert_allclose(cross, 0.0, atol=1e-6)
    along = np.linalg.norm(p - sc.goals_m[None], axis=-1)
    assert np.all(p[..., 0] <= sc.goals_m[None, :, 0] + env.step_m)
    first = int(np.argmax(np.all(along < env.step_m, axis=1)))
    assert first == int(np.ceil(np.linalg.norm(line, axis=1).max() / env.step_m)) - 1
    assert np.all(along[first:] < env.step_m)
    env.reset(seed=0)
    m = env.action_masks()[:, segments(env)[0]]
    assert m[:, 0].all() and not m[:, 1:].any()


def test_straight_trajectory_requires_the_edge_margin():
    with pytest.raises(ConfigError, match="edge_margin"):
        make_env("scenario.uav.edge_margin_m=10", trajectory="straight")


@pytest.mark.parametrize(
    ("overrides", "options", "heading"),
    [
        # NoTra at 15 m/s: 450 m = 30 steps, on the goal at slot 30, then hovers to slot 39.
        (("scenario.uav.speed_mps=15",), {"trajectory": "straight"}, 0),
        # 4 headings at 22.5 m/s, N = 22: 20 steps east land on the goal at slot 20 = N - 2; no
        # heading keeps the reserve (2 m + d_min); on the goal the fallback keeps flying its line.
        (
            (
                "scenario.mission.num_headings=4",
                "scenario.uav.speed_mps=22.5",
                "scenario.mission.num_slots=22",
            ),
            {},
            0,
        ),
    ],
    ids=["notra-15mps", "learned-4-headings"],
)
def test_uav_on_its_goal_early_keeps_the_constant_speed(overrides, options, heading):
    env = make_env(*overrides, **options)
    base = random_policy(0)

    def east(e: SwarmEnv) -> np.ndarray:
        a = base(e)
        m = e.action_masks()
        a[:, 0] = np.where(m[:, heading], heading, a[:, 0])
        return a

    run_episode(env, east)
