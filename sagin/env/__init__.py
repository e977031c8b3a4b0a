"""The swarm environment (Sec. IV-B): simulator, actions/masks/resolver, adapters.

Importing it registers the single-agent Gymnasium view (:mod:`sagin.env.single`),
``gymnasium.make("sagin/Swarm-v0")``; in one call: ``gymnasium.make("sagin.env:sagin/Swarm-v0")``.
"""

from sagin.env.single import ENV_ID, SwarmGymEnv, register_envs
from sagin.env.swarm import EnvOptions, SwarmEnv

register_envs()

__all__ = ["ENV_ID", "EnvOptions", "SwarmEnv", "SwarmGymEnv"]
