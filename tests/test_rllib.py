"""The swarm in RLlib: PPO through ``ParallelPettingZooEnv`` with action masking.

``examples/rllib_ppo.py`` on 3 UAVs, 2 fast-fading realizations and one mission per
iteration. The env keeps ``invalid_action="raise"``, so a run that completes has sampled
only allowed actions: the RLModule's masking is tested too.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("ray.rllib", reason="RLlib is optional: pip install -e '.[rllib]'")

import ray

from examples.rllib_ppo import main, make_env
from sagin.env.actions import random_masked_actions

TINY = ["scenario.uav.count=3", "scenario.channel.num_realizations=2"]


def test_the_rllib_env_carries_the_swarm_mask_as_rllib_expects():
    env = make_env({"profile": "quick", "overrides": TINY})
    swarm = env.par_env.env
    obs, _ = env.reset(seed=1)
    assert sorted(obs) == ["uav_0", "uav_1", "uav_2"]
    for agent, o in obs.items():
        assert env.observation_space[agent].contains(o)
        assert o["action_mask"].dtype == np.float32
    masks = np.stack([obs[a]["action_mask"] for a in swarm.possible_agents]).astype(bool)
    np.testing.assert_array_equal(masks, swarm.swarm.action_masks())
    a = random_masked_actions(masks, env.action_space["uav_0"].nvec, np.random.default_rng(0))
    _, rewards, terms, truncs, _ = env.step(dict(zip(swarm.possible_agents, a, strict=True)))
    assert set(rewards) == set(obs) and terms["__all__"] is False and truncs["__all__"] is False


@pytest.mark.slow
def test_rllib_ppo_trains_two_tiny_iterations():
    args = ["--iterations", "2", "--train-batch-size", "40", "--minibatch-size", "40",
            "--num-epochs", "1"] + [x for kv in TINY for x in ("--set", kv)]  # fmt: skip
    try:
        rows = main(args)
    finally:
        ray.shutdown()
    assert [r["iteration"] for r in rows] == [1.0, 2.0]
    assert rows[-1]["env_steps"] == 80 and rows[-1]["agent_steps"] == 240  # 2 missions x 3
    for row in rows:
        assert all(math.isfinite(v) for v in row.values()), row
    assert rows[-1]["episodes"] == 2 and rows[-1]["episode_return_mean"] > 0
