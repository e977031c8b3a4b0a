"""One world per mission: the layout and the Eves a mission draws reach every channel source.

With ``mission.eve: random`` each mission has its own Eve. The environment's CSI source (the
map or the true channel) and the true channel that scores every slot must all see her; a
source left on the profile's Eve scores the mission against a world that is not the mission's.
"""

from __future__ import annotations

import copy
import dataclasses

import numpy as np
import pytest

from sagin.ckm.csi import MissionWorld, PerfectCSI
from sagin.config import load_config
from sagin.env.missions import random_policy
from sagin.env.swarm import EnvOptions, SwarmEnv
from sagin.phy import channel
from sagin.phy.link import slot_secrecy_rates


@pytest.fixture(scope="module")
def cfg(tmp_path_factory):
    base = load_config(
        "quick",
        overrides=[
            "scenario.mission.eve=random",
            "scenario.uav.count=3",
            "scenario.channel.num_realizations=2",
        ],
    )
    return dataclasses.replace(
        base,
        ckm=dataclasses.replace(
            base.ckm,
            spacing_m=50.0,
            map_spacing_m=10.0,
            cache_dir=str(tmp_path_factory.mktemp("ckm")),
        ),
    )


@pytest.mark.parametrize("csi", ["ckm", "perfect"])
def test_random_eve_scores_every_source_on_the_missions_eve(cfg, csi):
    """The true rates in ``info`` are the true channel's at this mission's Eve, whatever the
    source of observations; checked slot by slot against a PerfectCSI of the mission's world."""
    env = SwarmEnv(cfg, EnvOptions(csi=csi))
    fixed_eve = env._base_scenario.eve_positions_m
    policy = random_policy(env.layout.nvec, 0)
    env.reset(seed=20000)
    world = env.scenario
    assert not np.allclose(world.eve_positions_m, fixed_eve)  # the mission's own Eve
    assert env.csi.scenario is world and env._truth.scenario is world
    oracle = PerfectCSI(world)
    for _ in range(4):
        fading = channel.draw_fast_fading(copy.deepcopy(env._rng), world)  # the step's draw
        _, _, _, _, info = env.step(policy(None, env.action_masks()))
        want = slot_secrecy_rates(
            world, env.positions, env.links, env.ma_positions, env.slot, fading, source=oracle
        ).ergodic_rate()
        np.testing.assert_allclose(info["secrecy_rate_bps_hz"], want, rtol=1e-12)


def test_a_world_change_reaches_every_source_sharing_it(cfg):
    """Sources built on one :class:`MissionWorld` read its current scenario, never a copy."""
    env = SwarmEnv(cfg, EnvOptions(csi="perfect"))
    world = MissionWorld(env.scenario)
    a, b = PerfectCSI(world), PerfectCSI(world)
    moved = dataclasses.replace(env.scenario, eve_positions_m=env.scenario.eve_positions_m + 1.0)
    world.scenario = moved
    assert a.scenario is moved and b.scenario is moved
    with pytest.raises(AttributeError):
        a.scenario = env.scenario  # type: ignore[misc]  # a source has no world of its own
