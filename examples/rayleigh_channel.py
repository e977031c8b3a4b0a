"""A second A2G channel model as a plugin: i.i.d. Rayleigh paths (rich scattering).

One file and one registration; then any command runs on it without editing the package:

    SAGIN_PLUGINS=examples.rayleigh_channel python train.py --profile quick \\
        --set scenario.channel.model=rayleigh
    SAGIN_PLUGINS=examples.rayleigh_channel python -m sagin.ckm build --profile quick \\
        --set scenario.channel.model=rayleigh

A model answers two questions (:class:`sagin.phy.channel_models.ChannelModel`): the ``L``
paths from an A2G BS to receivers at given positions (powers, phase lengths, departure and
arrival directions) and the per-path fast fading. Everything else (MA and BS steering vectors, the
link layer, Eve's channel, the channel knowledge map, which is rebuilt for a new model) follows.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from sagin.phy.channel_models import A2GPaths, PaperChannel, register_channel_model
from sagin.phy.scenario import Scenario


class RayleighPaths:
    """The paper's ``L`` path directions and lengths, the large-scale gain split equally over
    them (no dominant direct path) and zero-mean Rayleigh fading on each, ``CN(0, 1)``."""

    def __init__(self) -> None:
        self._geometry = PaperChannel()

    def a2g_paths(
        self, scenario: Scenario, bs: int, rx_positions_m: NDArray[np.float64]
    ) -> A2GPaths:
        paths = self._geometry.a2g_paths(scenario, bs, rx_positions_m)
        total = paths.power.sum(axis=-1, keepdims=True)
        return paths._replace(
            power=np.repeat(total / paths.power.shape[-1], paths.power.shape[-1], -1)
        )

    def fast_fading(
        self, rng: np.random.Generator, shape: tuple[int, ...], scenario: Scenario
    ) -> NDArray[np.complex128]:
        del scenario
        return (rng.standard_normal(shape) + 1j * rng.standard_normal(shape)) / np.sqrt(2.0)


register_channel_model("rayleigh", RayleighPaths())
