"""The swarm in BenchMARL: a custom task and BenchMARL's MAPPO.

``examples/benchmarl_mappo.py`` on 3 UAVs, 2 fast-fading realizations and one mission per
iteration. The env keeps ``invalid_action="raise"``, so a run that completes has sampled
only allowed joint actions: the joint mask is tested too. BenchMARL is not in ``[dev]`` (it
needs torchrl < 0.12, dev has >= 0.15), so CI skips this file; ``pip install -e
'.[benchmarl]'`` runs it.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip(
    "benchmarl", reason="BenchMARL is optional and not in [dev]: pip install -e '.[benchmarl]'"
)

from examples.benchmarl_mappo import JointDiscreteSwarm, main
from sagin.config import load_config
from sagin.env.actions import random_masked_actions
from sagin.env.parallel import SwarmParallelEnv
from sagin.env.swarm import EnvOptions

TINY = ["scenario.uav.count=3", "scenario.channel.num_realizations=2"]


def test_joint_actions_carry_the_swarm_mask_exactly():
    cfg = load_config("quick", overrides=TINY)
    env = JointDiscreteSwarm(
        SwarmParallelEnv(cfg, EnvOptions(csi="perfect"), mask_format="flat", flat_infos=True)
    )
    obs, _ = env.reset(seed=2)
    rng = np.random.default_rng(0)
    flat = env.env.swarm.action_masks()
    for u, agent in enumerate(env.possible_agents):
        joint = obs[agent]["action_mask"].astype(bool)
        assert env.observation_space(agent).contains(obs[agent])
        sub = np.array(np.unravel_index(np.arange(env.n), env.nvec)).T  # (prod(nvec), 3)
        offsets = np.concatenate([[0], np.cumsum(env.nvec)[:-1]])
        allowed = flat[u][sub + offsets].all(axis=1)  # every sub-action allowed
        np.testing.assert_array_equal(joint, allowed)
    a = random_masked_actions(flat, env.nvec, rng)
    actions = {
        agent: np.ravel_multi_index(tuple(a[u]), env.nvec)
        for u, agent in enumerate(env.possible_agents)
    }
    assert all(obs[agent]["action_mask"][actions[agent]] for agent in actions)
    _, rewards, _, truncations, _ = env.step(actions)
    assert set(rewards) == set(env.possible_agents) and not any(truncations.values())


@pytest.mark.slow
def test_benchmarl_mappo_trains_two_tiny_iterations(tmp_path):
    args = ["--iterations", "2", "--frames-per-batch", "40", "--minibatch-size", "40",
            "--minibatch-iters", "1", "--save-folder", str(tmp_path)]  # fmt: skip
    rows = main(args + [x for kv in TINY for x in ("--set", kv)])
    assert len(rows) == 2
    for row in rows:
        assert row["frames"] == 40 and row["episodes"] == 1  # one mission per iteration
        assert all(math.isfinite(row[k]) for k in ("episode_return_mean", "loss_objective",
                                                   "loss_critic", "loss_entropy")), row  # fmt: skip
        assert row["episode_return_mean"] > 0
