"""The learning side on Stable-Baselines3: MAPPO and IPPO on sb3-contrib's MaskablePPO.

* :class:`~policies.mappo.MAPPO` / :class:`~policies.mappo.IPPO` — the algorithms;
* :class:`~policies.actor_critic.MAPPOPolicy` — masked shared actor, centralized critic;
* :mod:`policies.extractors` — local and permutation-invariant global feature extractors.
"""

from policies.actor_critic import MAPPOPolicy, ValueNormalizer
from policies.extractors import CentralCriticExtractor, LocalExtractor
from policies.mappo import IPPO, MAPPO

__all__ = [
    "IPPO",
    "MAPPO",
    "CentralCriticExtractor",
    "LocalExtractor",
    "MAPPOPolicy",
    "ValueNormalizer",
]
