"""The A2G propagation model behind one small interface (``scenario.channel.model``).

A :class:`ChannelModel` answers two questions, the ``L`` paths from an A2G base station to
receivers at given positions and their fast fading; everything else (steering vectors, the
channels in path form, the link layer, the channel knowledge map, Eve's channel) follows from
the answers (:mod:`sagin.phy.channel`). :class:`PaperChannel` is the paper's model; a plugin
registers another by name (:func:`register_channel_model`) in the one table of them,
:data:`sagin.config.CHANNEL_MODELS`, which also validates the name when a configuration is
loaded.
"""

from __future__ import annotations

from typing import NamedTuple, Protocol, cast

import numpy as np
from numpy.typing import NDArray

from sagin.config import CHANNEL_MODELS, ConfigError
from sagin.phy.blockage import direct_path_power_factor
from sagin.phy.fading import rician_fading
from sagin.phy.multipath import a2g_path_geometry, path_power_fractions
from sagin.phy.pathloss import a2g_path_loss_db, large_scale_gain
from sagin.phy.scenario import Scenario

__all__ = ["A2GPaths", "ChannelModel", "PaperChannel", "channel_model", "register_channel_model"]


class A2GPaths(NamedTuple):
    """Parameters of the ``L`` paths of A2G links: all a channel needs besides the MA positions.

    This is what the channel knowledge map stores (:mod:`sagin.ckm`): the channel follows
    analytically for any MA configuration.
    """

    power: NDArray[np.float64]
    """(..., L) path power ``beta p_l`` (linear)."""
    phase_length_m: NDArray[np.float64]
    """(..., L) length that sets each path's phase ``exp(-j 2 pi d_l / lambda)`` [m]; a common
    offset across paths (e.g. excess lengths ``d_l - d_1``) changes no rate."""
    tx_directions: NDArray[np.float64]
    """(..., L, 3) departure directions u_{t,l} at the BS (unit)."""
    rx_directions: NDArray[np.float64]
    """(..., L, 3) arrival directions u_{r,l}; only the horizontal components act on the MA."""


class ChannelModel(Protocol):
    """What the simulator asks of an A2G propagation model (``scenario.channel.model``).

    Everything else follows from these two answers: the MA and BS steering vectors, the path
    form of the channels, the link layer, the channel knowledge map (which Kriges the path
    parameters the model gives at its measurement points) and Eve's channel (the paths at her
    position). A model must be deterministic in the positions (a map of it must exist) and
    keep ``L = scenario.config.channel.num_paths`` paths.
    """

    def a2g_paths(
        self, scenario: Scenario, bs: int, rx_positions_m: NDArray[np.float64]
    ) -> A2GPaths:
        """The ``L`` paths from A2G BS ``bs`` to receivers at ``rx_positions_m`` (..., 3) [m]:
        powers ``beta p_l`` (linear, their sum the large-scale gain), phase lengths [m], and
        unit departure and arrival directions (..., L, 3)."""
        ...

    def fast_fading(
        self, rng: np.random.Generator, shape: tuple[int, ...], scenario: Scenario
    ) -> NDArray[np.complex128]:
        """Per-path fast-fading factors of ``shape`` (..., L) with ``E|f|^2 = 1``."""
        ...


class PaperChannel:
    """The paper's model (Sec. II-B): one direct and ``L - 1`` single-bounce paths via static
    scatterers, the urban LoS-probability path loss (eq. pathloss_A2G) split over the paths by
    elevation, and Rician fast fading per path (``channel.rician_k_db``)."""

    def a2g_paths(
        self, scenario: Scenario, bs: int, rx_positions_m: NDArray[np.float64]
    ) -> A2GPaths:
        ch = scenario.config.channel
        wl = float(scenario.wavelength_m[bs])
        geo = a2g_path_geometry(
            rx_positions_m, scenario.a2g_positions_m[bs], scenario.scatterers_m[bs]
        )
        beta = large_scale_gain(a2g_path_loss_db(geo.distance_m, geo.elevation_deg, wl, ch))
        power = beta[..., None] * path_power_fractions(geo.elevation_deg, ch)
        if len(scenario.blockers_m):  # new buildings on the direct path (world_change)
            power[..., 0] *= direct_path_power_factor(
                rx_positions_m,
                scenario.a2g_positions_m[bs],
                scenario.blockers_m,
                scenario.config.world_change.blockage_loss_db,
            )
        return A2GPaths(power, geo.path_length_m, geo.tx_directions, geo.rx_directions)

    def fast_fading(
        self, rng: np.random.Generator, shape: tuple[int, ...], scenario: Scenario
    ) -> NDArray[np.complex128]:
        return rician_fading(rng, shape, scenario.config.channel.rician_k_db)


def register_channel_model(name: str, model: ChannelModel) -> None:
    """Make ``model`` available as ``scenario.channel.model: <name>`` (e.g. from a plugin,
    :mod:`sagin.plugins`; ``examples/rayleigh_channel.py`` is one), in
    :data:`sagin.config.CHANNEL_MODELS`.

    :raises ValueError: ``name`` is taken.
    """
    CHANNEL_MODELS.register(name, model)


def channel_model(scenario: Scenario) -> ChannelModel:
    """The model ``scenario.channel.model`` names.

    :raises ConfigError: an unknown name (naming the key and the registered models).
    """
    name = scenario.config.channel.model
    if name not in CHANNEL_MODELS:
        raise ConfigError(f"scenario.channel.model: {CHANNEL_MODELS.unknown(name)}")
    # The table holds ChannelModels only (register_channel_model); the configuration layer that
    # owns it cannot name the type.
    return cast(ChannelModel, CHANNEL_MODELS.lookup(name))


register_channel_model("paper", PaperChannel())
