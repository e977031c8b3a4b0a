"""Feature extractors: the actor reads the local observation, the critic the global state.

The environment's observations are a Dict ``{"local": (D_local,), "global": (U * D_x + B,)}``
(:class:`sagin.env.SwarmEnv`): ``global`` stacks every agent's state ``x_v`` (eq.
uav_state_feature) followed by the ``B`` BS loads, in the same order for every agent.
"""

from __future__ import annotations

import torch as th
from gymnasium import spaces
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

__all__ = ["CentralCriticExtractor", "LocalExtractor", "global_state_layout"]


def global_state_layout(
    observation_space: spaces.Dict, num_agents: int, num_bs: int
) -> tuple[int, int]:
    """``(D_x, D_local)``: the per-agent state width in ``obs["global"]`` and the local width.

    :raises ValueError: ``global`` is not ``num_agents`` states followed by ``num_bs`` loads.
    """
    d_global = int(observation_space["global"].shape[0])
    d_local = int(observation_space["local"].shape[0])
    if num_agents < 1 or (d_global - num_bs) % num_agents != 0:
        raise ValueError(
            f"global state of size {d_global} is not {num_agents} agents x D_x + {num_bs} loads"
        )
    return (d_global - num_bs) // num_agents, d_local


class LocalExtractor(BaseFeaturesExtractor):
    """Decentralized execution: only ``obs["local"]`` (eq. uav_observation_feature) passes."""

    def __init__(self, observation_space: spaces.Dict) -> None:
        super().__init__(observation_space, int(observation_space["local"].shape[0]))

    def forward(self, observations: dict[str, th.Tensor]) -> th.Tensor:
        return observations["local"]


class CentralCriticExtractor(BaseFeaturesExtractor):
    """Permutation-invariant centralized critic input (Sec. V-A: mean pooling).

    A shared per-agent encoder embeds each ``x_v`` of the global state; the embeddings are
    mean-pooled (invariant to the order of the agents), and the agent's own local observation
    and the BS loads are appended so the value is agent-specific.

    :param num_agents: U, agents stacked in ``obs["global"]``.
    :param num_bs: B, BS loads at the end of ``obs["global"]``.
    :param encoder_dims: widths of the per-agent encoder.
    :param activation_fn: activation of the encoder.
    """

    def __init__(
        self,
        observation_space: spaces.Dict,
        num_agents: int,
        num_bs: int,
        encoder_dims: tuple[int, ...] = (128, 128),
        activation_fn: type[nn.Module] = nn.Tanh,
    ) -> None:
        self.state_dim, d_local = global_state_layout(observation_space, num_agents, num_bs)
        self.num_agents, self.num_bs = num_agents, num_bs
        layers: list[nn.Module] = []
        last = self.state_dim
        for width in encoder_dims:
            layers += [nn.Linear(last, width), activation_fn()]
            last = width
        super().__init__(observation_space, last + d_local + num_bs)
        self.encoder = nn.Sequential(*layers)

    def forward(self, observations: dict[str, th.Tensor]) -> th.Tensor:
        g = observations["global"]
        states = g[:, : self.num_agents * self.state_dim].reshape(
            -1, self.num_agents, self.state_dim
        )
        pooled = self.encoder(states).mean(dim=1)
        loads = g[:, self.num_agents * self.state_dim :]
        return th.cat([pooled, observations["local"], loads], dim=1)
