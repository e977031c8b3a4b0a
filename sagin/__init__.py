"""sagin: secure SAGIN downlink to a UAV swarm with movable antennas.

Physics (Sec. II of the paper): :mod:`sagin.scenario`, :mod:`sagin.ephemeris`,
:mod:`sagin.arrays`, :mod:`sagin.channel`, :mod:`sagin.link`, :mod:`sagin.energy`;
configuration: :mod:`sagin.config`.
"""

__version__ = "0.1.0"
