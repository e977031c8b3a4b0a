"""sagin: secure SAGIN downlink to a UAV swarm with movable antennas.

Layers, bottom to top (an import only points down): :mod:`sagin.config`; the physical world
:mod:`sagin.phy` (Sec. II); what a UAV knows, :mod:`sagin.ckm` (the channel knowledge map and
the CSI sources, Sec. III-A); the environment :mod:`sagin.env` (Sec. IV-B) and the learned
variants :mod:`sagin.variants`; figures :mod:`sagin.plots`; the learner (the top-level package
``policies``); the baselines :mod:`sagin.baselines`; the experiments :mod:`sagin.experiments`
and :mod:`sagin.evaluate` (Sec. V).
"""

__version__ = "0.1.0"
