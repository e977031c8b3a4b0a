"""The planning API of :class:`SwarmEnv`: what an optimizer or a heuristic
reads besides the observation. A new baseline is written against it in a few lines, with no
private member of the environment."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from examples.heuristic_baseline import goal_and_gain_heuristic
from sagin.config import load_config
from sagin.env.missions import DEV_SEED, random_policy, run_missions
from sagin.env.swarm import EnvOptions, SwarmEnv


@pytest.fixture(scope="module")
def env(tmp_path_factory) -> SwarmEnv:
    base = load_config("quick", overrides=["scenario.channel.num_realizations=4"])
    cfg = dataclasses.replace(
        base,
        ckm=dataclasses.replace(
            base.ckm, spacing_m=50.0, map_spacing_m=10.0,
            cache_dir=str(tmp_path_factory.mktemp("ckm")),
        ),
    )  # fmt: skip
    return SwarmEnv(cfg, EnvOptions(csi="ckm", true_metrics=True))


def test_a_heuristic_on_the_planning_api_keeps_every_constraint_and_beats_random(env):
    policy = goal_and_gain_heuristic(env)
    obs, _ = env.reset(seed=DEV_SEED)
    while True:
        masks = env.action_masks()
        a = policy(obs, masks)
        assert masks[np.arange(len(a))[:, None], env.layout.offsets[None] + a].all()
        plan = env.preview(a)
        obs, _, _, truncated, info = env.step(a)
        # preview is what step executes
        np.testing.assert_array_equal(plan.links, env.links)
        np.testing.assert_allclose(plan.positions_m, env.positions)
        assert sum(info["violations"].values()) == 0
        if truncated:
            break
    seeds = [DEV_SEED, DEV_SEED + 1]
    mine = run_missions(env, policy, seeds).see_bpj.mean()
    rand = run_missions(env, random_policy(env.layout.nvec, 1), seeds).see_bpj.mean()
    assert mine > rand


def test_planning_reads_are_consistent_and_read_only(env):
    env.reset(seed=3)
    gains = env.candidate_gains
    u, b = env.num_agents, env.scenario.num_bs
    assert gains.shape == (u, b, len(env.scenario.ma_shifts_m))
    with pytest.raises(ValueError):
        gains[0, 0, 0] = 1.0
    assert np.linalg.norm(env.scenario.ma_shifts_m[env.nominal_shift]) == pytest.approx(0.0)
    vis = env.visible_links(env.positions, env.slot)
    assert vis.shape == (u, b) and vis[:, :2].all()  # the A2G BSs are always visible
    # the look-ahead at a heading is the candidate gain where the heading led (A2G BSs)
    heading = np.argmax(env.action_masks()[:, : env.layout.nvec[0]], axis=1)
    ahead = env.lookahead_gains()[np.arange(u), heading]
    target = env.proposed_positions(heading)
    env.step(np.stack([heading, np.zeros(u, int), np.full(u, env.nominal_shift)], axis=1))
    moved = np.all(np.isclose(env.positions, target), axis=1)
    assert moved.any()
    np.testing.assert_allclose(env.candidate_gains[moved, :2], ahead[moved, :2], rtol=1e-9)
