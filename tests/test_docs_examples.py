"""The documentation's own code: the extending examples it shows (examples/custom_reward.py,
examples/heuristic_baseline.py)."""

from __future__ import annotations

import numpy as np
import pytest

from examples import custom_reward, heuristic_baseline
from sagin.config import load_config
from sagin.env.actions import random_masked_actions
from sagin.env.swarm import EnvOptions
from sagin.env.vec import SwarmVecEnv

TINY = ["scenario.uav.count=3", "scenario.channel.num_realizations=2"]


def test_the_reward_wrapper_rewards_each_uav_its_secrecy_rate():
    vec = custom_reward.SecrecyRateReward(
        SwarmVecEnv(load_config("quick", overrides=TINY), EnvOptions(csi="perfect"))
    )
    vec.reset()
    rng = np.random.default_rng(0)
    for _ in range(3):
        masks = np.stack(vec.env_method("action_masks"))
        actions = random_masked_actions(masks, vec.get_attr("layout")[0].nvec, rng)
        _, rewards, _, infos = vec.step(actions)
        assert rewards.dtype == np.float32 and rewards.shape == (3,)
        np.testing.assert_allclose(rewards, [i["secrecy_rate_bps_hz"] for i in infos], rtol=1e-6)


@pytest.mark.slow
def test_mappo_trains_on_the_custom_reward():
    model = custom_reward.main(["--missions", "1", *(x for s in TINY for x in ("--set", s))])
    assert model.num_timesteps == 40 * 3


def test_the_heuristic_baseline_example_beats_random():
    scores = heuristic_baseline.main(["--episodes", "2", "--set", "scenario.uav.count=3"])
    assert scores["goal-and-gain"] > scores["random masked"] > 0
