"""The swarm environment (Sec. IV-B): simulator, actions/masks/resolver, adapters."""

from sagin.env.swarm import EnvOptions, SwarmEnv

__all__ = ["EnvOptions", "SwarmEnv"]
