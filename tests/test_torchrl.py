"""The swarm in TorchRL: its PettingZoo wrapper, its spec checker and a rollout."""

from __future__ import annotations

import warnings

import pytest

torchrl = pytest.importorskip("torchrl")

from torchrl.envs.libs.pettingzoo import PettingZooWrapper  # noqa: E402
from torchrl.envs.utils import check_env_specs  # noqa: E402

from sagin.config import load_config  # noqa: E402
from sagin.env.parallel import parallel_env  # noqa: E402
from sagin.env.swarm import EnvOptions  # noqa: E402


def test_torchrl_wraps_checks_and_rolls_out_a_mission():
    cfg = load_config(
        "quick", overrides=["scenario.uav.count=3", "scenario.channel.num_realizations=2"]
    )
    pz = parallel_env(cfg, EnvOptions(csi="perfect"), mask_format="flat", flat_infos=True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # "tested with PettingZoo 1.24.3"
        env = PettingZooWrapper(pz, use_mask=True, categorical_actions=True)
    check_env_specs(env)
    td = env.rollout(cfg.scenario.mission.num_slots + 5)  # masked random actions
    assert td.batch_size[0] == cfg.scenario.mission.num_slots  # stops at the mission's end
    assert td["next", "uav", "reward"].shape == (cfg.scenario.mission.num_slots, 3, 1)
    assert bool(td["next", "done"][-1])
    info = td["next", "uav", "info"]
    assert float(info["episode/see_swarm_bpj"][-1, 0]) > 0  # the mission's totals at its end
