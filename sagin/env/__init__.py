"""The swarm environment (Sec. IV-B): simulator, actions/masks/resolver, adapters.

``import sagin`` registers the single-agent Gymnasium view (:mod:`sagin.env.single`),
``gymnasium.make("sagin/Swarm-v0")``; in one call: ``gymnasium.make("sagin:sagin/Swarm-v0")``.
"""

from sagin.env.single import ENV_ID, SwarmGymEnv
from sagin.env.swarm import EnvOptions, SwarmEnv

__all__ = ["ENV_ID", "EnvOptions", "SwarmEnv", "SwarmGymEnv"]
