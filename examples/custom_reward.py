"""A different reward without editing the package: an SB3 ``VecEnvWrapper`` over the swarm.

    python -m examples.custom_reward --missions 4 --set scenario.uav.count=3

The swarm's own reward is the hybrid SEE reward (``hybrid`` in :mod:`sagin.env.reward`), tuned by
``train.reward_beta``, ``train.credit`` and ``train.reward_position``. Another reward is a
wrapper that rewrites the rewards from the per-UAV metrics every step reports in ``infos``;
here each UAV's secrecy spectral efficiency in the slot [bit/s/Hz], with the propulsion energy
left out. The project's MAPPO trains on the wrapped VecEnv as on the plain one.

Where the metrics come from: ``infos`` are the true channel's unless the env runs with
``true_metrics=False``, in which case they are the CSI source's. So use the wrapper with
``csi="perfect"``, or with ``csi="ckm"`` and ``true_metrics=False`` (how ``train.py`` trains
the CKM variants), and the reward stays on the agents' side of the CSI line.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence

import numpy as np
from stable_baselines3.common.vec_env import VecEnvWrapper
from stable_baselines3.common.vec_env.base_vec_env import VecEnvObs, VecEnvStepReturn

from policies import MAPPO
from sagin.config import load_config
from sagin.env.swarm import EnvOptions
from sagin.env.vec import SwarmVecEnv


class SecrecyRateReward(VecEnvWrapper):
    """Each UAV's reward is its own secrecy rate in the slot [bit/s/Hz] (energy ignored).

    :param venv: a :class:`~sagin.env.vec.SwarmVecEnv` (one sub-environment per UAV).
    """

    def reset(self) -> VecEnvObs:
        return self.venv.reset()

    def step_wait(self) -> VecEnvStepReturn:
        obs, _, dones, infos = self.venv.step_wait()
        rewards = np.array([info["secrecy_rate_bps_hz"] for info in infos], np.float32)
        return obs, rewards, dones, infos


def main(argv: Sequence[str] | None = None) -> MAPPO:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--profile", default="quick")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--missions", type=int, default=4, help="training missions")
    args = ap.parse_args(argv)
    cfg = load_config(args.profile, overrides=args.set)
    vec = SecrecyRateReward(SwarmVecEnv(cfg, EnvOptions(csi="perfect")))
    slots = cfg.scenario.mission.num_slots
    model = MAPPO("MultiInputPolicy", vec, n_steps=slots, batch_size=slots, seed=0, device="cpu")
    model.learn(args.missions * slots * vec.num_envs)
    print(f"trained {model.num_timesteps} agent-steps on the secrecy-rate reward")
    return model


if __name__ == "__main__":
    main()
