"""The swarm environment (Sec. IV-B): the simulator and its adapters.

:class:`SwarmEnv` (:mod:`sagin.env.swarm`) composes the dynamics (:mod:`sagin.env.dynamics`:
the masks of :mod:`sagin.env.actions`, kinematics and the joint resolver of
:mod:`sagin.env.resolver`), the reward (:mod:`sagin.env.reward`, named functions) and the
observation (:mod:`sagin.env.observation`) under its :class:`EnvOptions`
(:mod:`sagin.env.options`), and with a changing swarm the roster of who flies when
(:mod:`sagin.env.roster`); :mod:`sagin.env.parallel`, :mod:`sagin.env.vec` and
:mod:`sagin.env.single` adapt it to PettingZoo, SB3 and Gymnasium.

``import sagin`` registers the single-agent Gymnasium view (:mod:`sagin.env.single`),
``gymnasium.make("sagin/Swarm-v0")``; in one call: ``gymnasium.make("sagin:sagin/Swarm-v0")``.
"""

from sagin.env.options import EnvOptions
from sagin.env.single import ENV_ID, SwarmGymEnv
from sagin.env.swarm import SwarmEnv

__all__ = ["ENV_ID", "EnvOptions", "SwarmEnv", "SwarmGymEnv"]
