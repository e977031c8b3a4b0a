"""``scenario.mission.collision_check: segment``: d_min between the slot instants
too.

The paper keeps ``d_min`` at the slot instants only (eq. mobility_collision); UAVs then pass
through each other mid-slot (measured below). The segment check keeps every UAV able to fall back to
its forced flight to the goal; these tests check that it holds on the flown segments under
random and adversarial policies, on fixed and random layouts, at 2 to 20 UAVs and larger
``d_min``, never runs out of moves, and that its pieces agree with independent computations
(the checker of ``envcheck.py`` re-derives every mask with its own path recurrence).
"""

from __future__ import annotations

import numpy as np
import pytest
from envcheck import CHEAP, area_centre, hyp, make_env, random_policy, run_episode, steer
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from sagin.config import ConfigError, load_config
from sagin.env.resolver import (
    InfeasibleStepError,
    closest_approach_m,
    fallback_paths_m,
    path_conflicts,
)

SEGMENT = "scenario.mission.collision_check=segment"
seeds = st.integers(0, 2**31 - 1)


@hyp(30)
@given(
    u=st.sampled_from([2, 5, 8, 20]),
    layout=st.sampled_from(["fixed", "random"]),
    k=st.sampled_from([4, 8, 12]),
    d_min=st.sampled_from([3.0, 8.0]),
    seed=seeds,
)
def test_random_masked_policy_keeps_d_min_on_every_segment(u, layout, k, d_min, seed):
    assume(not (u == 20 and layout == "random" and d_min > 3))  # 20 do not fit an edge then
    env = make_env(SEGMENT, f"scenario.uav.count={u}", f"scenario.mission.layout={layout}",
                   f"scenario.mission.num_headings={k}",
                   f"scenario.uav.min_separation_m={d_min}")  # fmt: skip
    chk = run_episode(env, random_policy(seed), seed=seed)
    assert chk.segment


@hyp(20)
@given(
    u=st.sampled_from([5, 8, 20]),
    target=st.sampled_from(["centre", "uav0", "swap"]),
    seed=seeds,
)
def test_converging_policies_keep_d_min_on_every_segment(u, target, seed):
    """Every UAV heads for one point (the centre, UAV 0) or for another UAV's goal (the
    swarm's order reversed, so that every path crosses), the cases that run the instant
    check out of moves (MODEL.md)."""
    env = make_env(SEGMENT, f"scenario.uav.count={u}")
    targets = {
        "centre": area_centre,
        "uav0": lambda e: e.positions[0],
        "swap": lambda e: e.scenario.goals_m[::-1],
    }[target]
    run_episode(env, steer(targets, random_policy(seed)), seed=seed)


def test_at_20_uavs_the_segment_check_closes_the_gap_the_instant_check_leaves():
    """The instant check's defect (MODEL.md: 209 of 76 000 pair-slots below d_min at 20 UAVs,
    down to 0 m, while d_min holds at every instant), and the segment check without it."""
    from sagin.env.missions import random_policy as masked_policy
    from sagin.env.swarm import EnvOptions, SwarmEnv

    closest = {}
    for mode in ("instant", "segment"):
        overrides = [*CHEAP, "scenario.uav.count=20", f"scenario.mission.collision_check={mode}"]
        cfg = load_config("quick", overrides=overrides)
        env = SwarmEnv(cfg, EnvOptions(csi="perfect", true_metrics=False))
        worst = np.inf
        for seed in range(3):
            obs, _ = env.reset(seed=seed)
            pol = masked_policy(env.layout.nvec, seed=seed)
            done = False
            while not done:
                before = env.positions.copy()
                obs, _, _, done, _ = env.step(pol(obs, env.action_masks()))
                d = closest_approach_m(before[:, None], env.positions[:, None], before[None],
                                       env.positions[None])  # fmt: skip
                np.fill_diagonal(d, np.inf)
                worst = min(worst, float(d.min()))
        closest[mode] = worst
    d_min = cfg.scenario.uav.min_separation_m
    assert closest["instant"] < d_min <= closest["segment"] + 1e-6


def test_the_fallback_path_is_what_notra_flies():
    """fallback_paths_m from the starts is, to the bit, the flight of the straight-line
    ablation (its every move is the forced one), through the goal and back included."""
    env = make_env(SEGMENT, "scenario.uav.count=5", "scenario.uav.speed_mps=23.0",
                   trajectory="straight")  # fmt: skip
    sc = env.scenario
    env.reset(seed=0)
    flown = [env.positions.copy()]
    done = False
    while not done:
        _, _, _, done, _ = env.step(np.zeros((env.num_agents, len(env.layout.nvec)), int))
        flown.append(env.positions.copy())
    line = sc.goals_m - sc.starts_m
    line_dir = line / np.linalg.norm(line, axis=1, keepdims=True)
    path = fallback_paths_m(sc.starts_m, sc.goals_m, line_dir, 0, env.num_slots, env.step_m)
    np.testing.assert_array_equal(np.stack(flown, axis=1), path)
    # 450 m at 23 m per slot: the UAVs arrive before the last slot and turn back at the goal
    gap = np.linalg.norm(path[:, -2] - sc.goals_m, axis=-1)
    assert np.all((gap > 0) & (gap <= env.step_m))


_pt = st.tuples(st.floats(0, 60), st.floats(0, 60))


@settings(max_examples=150, deadline=None)
@given(st.lists(st.lists(_pt, min_size=4, max_size=4), min_size=2, max_size=6),
       st.floats(0.5, 10.0))  # fmt: skip
def test_path_conflicts_agree_with_every_slot_solved(paths, d_min):
    """The bounding-box and end-point shortcuts never change the answer."""
    p = np.asarray(paths, np.float64)  # (P, T + 1, 2)
    got = path_conflicts(p, p, d_min)
    gap = closest_approach_m(p[:, None, :-1], p[:, None, 1:], p[None, :, :-1], p[None, :, 1:])
    np.testing.assert_array_equal(got, gap.min(axis=-1) < d_min - 1e-6)


def test_a_layout_whose_straight_flights_collide_is_refused_at_reset():
    env = make_env(SEGMENT, "scenario.uav.count=2")
    sc = env.scenario
    starts = np.array([[25.0, 100.0], [25.0, 300.0]])
    goals = np.array([[475.0, 300.0], [475.0, 100.0]])  # the two lines cross mid-way
    env._set_layout(starts, goals)
    with pytest.raises(InfeasibleStepError, match="collision_check=segment: UAVs 0 and 1"):
        env.reset(seed=0)
    env._set_layout(sc.starts_m, sc.goals_m)
    env.reset(seed=0)  # the configured layout is fine


def test_an_unknown_collision_check_is_refused_by_name():
    with pytest.raises(ConfigError, match=r"scenario\.mission\.collision_check"):
        load_config("quick", overrides=["scenario.mission.collision_check=sometimes"])
