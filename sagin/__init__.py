"""sagin: secure SAGIN downlink to a UAV swarm with movable antennas.

Layers, bottom to top (an import only points down): :mod:`sagin.config`; the physical world
:mod:`sagin.phy` (Sec. II); what a UAV knows, :mod:`sagin.ckm` (the channel knowledge map and
the CSI sources, Sec. III-A); the environment :mod:`sagin.env` (Sec. IV-B) and the learned
variants :mod:`sagin.variants`; the baselines :mod:`sagin.baselines`; the learner (the
top-level package ``policies``); on top the experiments :mod:`sagin.experiments`, the
evaluation :mod:`sagin.evaluate` and the figures :mod:`sagin.plots` (Sec. V), and every
command line (``__main__``).

Importing the package registers the Gymnasium id :data:`ENV_ID`, as other environment packages
do, with a string entry point: ``gymnasium.make("sagin/Swarm-v0")`` then imports the
environment, ``import sagin`` itself imports only Gymnasium.
"""

import os

# One BLAS thread unless the user says otherwise: the simulator's linear algebra is many small
# batched problems, slower with contending BLAS threads (docs/PERFORMANCE.md). Set before
# Gymnasium imports numpy, so that every ``python -m sagin.<module>`` gets it.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import gymnasium as _gymnasium

__version__ = "0.1.0"

ENV_ID = "sagin/Swarm-v0"
"""Gymnasium id of :class:`sagin.env.single.SwarmGymEnv` (the whole swarm as one agent)."""

if ENV_ID not in _gymnasium.registry:
    _gymnasium.register(ENV_ID, entry_point="sagin.env.single:SwarmGymEnv")
