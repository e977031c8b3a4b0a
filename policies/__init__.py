"""The learning side on Stable-Baselines3: MAPPO and IPPO on sb3-contrib's MaskablePPO, MADDPG
on SB3's OffPolicyAlgorithm.

* :class:`~policies.mappo.MAPPO` / :class:`~policies.mappo.IPPO` — the on-policy algorithms;
* :class:`~policies.actor_critic.MAPPOPolicy` — masked shared actor, centralized critic;
* :mod:`policies.extractors` — local and permutation-invariant global feature extractors;
* :class:`~policies.wrappers.ParallelEnvVec` — any homogeneous PettingZoo ``ParallelEnv`` as a
  parameter-sharing VecEnv that MAPPO and IPPO train (masks, agents that leave or join);
* :class:`~policies.maddpg.MADDPG` — MADDPG-CSI, with :class:`~policies.maddpg_policy.MADDPGPolicy`
  (shared masked Gumbel-softmax actor, centralized Q-critics, targets) and
  :class:`~policies.buffers.SwarmReplayBuffer` (whole swarm slots with their masks).
"""

from policies.actor_critic import MAPPOPolicy, ValueNormalizer
from policies.buffers import SwarmReplayBuffer
from policies.extractors import CentralCriticExtractor, LocalExtractor
from policies.maddpg import MADDPG
from policies.maddpg_policy import MADDPGPolicy
from policies.mappo import IPPO, MAPPO
from policies.wrappers import ParallelEnvVec

__all__ = [
    "IPPO",
    "MADDPG",
    "MAPPO",
    "CentralCriticExtractor",
    "LocalExtractor",
    "MADDPGPolicy",
    "MAPPOPolicy",
    "ParallelEnvVec",
    "SwarmReplayBuffer",
    "ValueNormalizer",
]
