"""Feature extractors: the actor reads the local observation, the critic the global state.

The environment's observations are a Dict ``{"local": (D_local,), "global": (U * D_x + B,)}``
(:class:`sagin.env.SwarmEnv`): ``global`` stacks every agent's state ``x_v`` (eq.
uav_state_feature) followed by the ``B`` BS loads, in the same order for every agent.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import torch as th
from gymnasium import spaces
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, create_mlp
from stable_baselines3.common.vec_env import VecEnv
from torch import nn

__all__ = [
    "LINK_HEAD",
    "CentralCriticExtractor",
    "GroupedFeatures",
    "LocalExtractor",
    "LocalGlobalExtractor",
    "SwarmDims",
    "global_state_layout",
    "swarm_dims",
    "unique_rows",
    "with_swarm_dims",
]

LINK_HEAD = 1
"""Index of the link head in a UAV's MultiDiscrete action ``[K_dir, B, ...]`` (both MA modes,
:class:`sagin.env.actions.ActionLayout`): one value per BS, so its size is ``B``."""


class GroupedFeatures(NamedTuple):
    """A critic's features with the part that samples of one swarm slot share kept once.

    The features of sample ``i`` are, in :class:`CentralCriticExtractor`'s column order,
    ``[shared[inverse[i], :E], local[i], shared[inverse[i], E:]]``.
    """

    shared: th.Tensor
    """(groups, E + B): each distinct global state's pooled embedding and BS loads."""
    local: th.Tensor
    """(n, D_local): each sample's own local observation."""
    inverse: th.Tensor
    """(n,) int64: the group of each sample."""


class SwarmDims(NamedTuple):
    """The sizes a centralized critic needs to read ``obs["global"]``."""

    num_agents: int
    """U, agents stacked in ``obs["global"]``."""
    num_bs: int
    """B, BS loads at the end of ``obs["global"]``."""


def swarm_dims(env: VecEnv) -> SwarmDims:
    """``(U, B)`` of a swarm VecEnv with one sub-environment per UAV (``SwarmVecEnv``).

    ``U`` is ``num_envs``: a ``SwarmVecEnv`` holds one swarm, whose ``U`` UAVs are its
    sub-environments. ``B`` is the size of the action's link head (:data:`LINK_HEAD`).
    A VecEnv that states its layout as a ``critic_dims`` attribute (a :class:`SwarmDims`, as
    :class:`~policies.wrappers.ParallelEnvVec` does) gives that one instead.

    :raises ValueError: the action space is no MultiDiscrete with a link head.
    """
    stated = getattr(env, "critic_dims", None)
    if isinstance(stated, SwarmDims):
        return stated
    action_space = env.action_space
    if not isinstance(action_space, spaces.MultiDiscrete) or len(action_space.nvec) <= LINK_HEAD:
        raise ValueError(
            f"cannot infer the number of BSs from the action space {action_space} (expected "
            "MultiDiscrete [K_dir, B, ...]): pass num_agents and num_bs explicitly"
        )
    return SwarmDims(int(env.num_envs), int(action_space.nvec[LINK_HEAD]))


def with_swarm_dims(kwargs: dict[str, Any] | None, env: Any) -> dict[str, Any]:
    """A copy of a critic's ``kwargs`` with ``num_agents`` and ``num_bs`` from
    :func:`swarm_dims` where they are missing (given ones win); as given if ``env`` is no
    VecEnv (a model being loaded has none yet)."""
    kwargs = dict(kwargs or {})
    if isinstance(env, VecEnv) and not {"num_agents", "num_bs"} <= kwargs.keys():
        for name, value in swarm_dims(env)._asdict().items():
            kwargs.setdefault(name, value)
    return kwargs


def _width(observation_space: spaces.Dict, key: str) -> int:
    """The size of the flat Box ``observation_space[key]``."""
    shape = observation_space[key].shape
    assert shape is not None  # a Box always has one
    return int(shape[0])


def global_state_layout(
    observation_space: spaces.Dict, num_agents: int, num_bs: int
) -> tuple[int, int]:
    """``(D_x, D_local)``: the per-agent state width in ``obs["global"]`` and the local width.

    :raises ValueError: ``global`` is not ``num_agents`` states followed by ``num_bs`` loads.
    """
    d_global = _width(observation_space, "global")
    d_local = _width(observation_space, "local")
    if num_agents < 1 or (d_global - num_bs) % num_agents != 0:
        raise ValueError(
            f"global state of size {d_global} is not {num_agents} agents x D_x + {num_bs} loads"
        )
    return (d_global - num_bs) // num_agents, d_local


class LocalExtractor(BaseFeaturesExtractor):
    """Decentralized execution: only ``obs["local"]`` (eq. uav_observation_feature) passes."""

    def __init__(self, observation_space: spaces.Dict) -> None:
        super().__init__(observation_space, _width(observation_space, "local"))

    def forward(self, observations: dict[str, th.Tensor]) -> th.Tensor:
        return observations["local"]


class LocalGlobalExtractor(BaseFeaturesExtractor):
    """``obs["local"]`` followed by ``obs["global"]``: an actor that sees the whole swarm.

    Not decentralized execution: a diagnostic (``train.actor_input: global``) that measures how
    much of a gap is the actor's missing information rather than its learning.
    """

    def __init__(self, observation_space: spaces.Dict) -> None:
        width = _width(observation_space, "local") + _width(observation_space, "global")
        super().__init__(observation_space, width)

    def forward(self, observations: dict[str, th.Tensor]) -> th.Tensor:
        return th.cat([observations["local"], observations["global"]], dim=1)


class CentralCriticExtractor(BaseFeaturesExtractor):
    """Permutation-invariant centralized critic input (Sec. V-A: mean pooling).

    A shared per-agent encoder embeds each ``x_v`` of the global state; the embeddings are
    mean-pooled (invariant to the order of the agents), and the agent's own local observation
    and the BS loads are appended so the value is agent-specific.

    The U agents of a swarm slot carry the same global state, so a batch holds few distinct
    ones (one in a rollout step, at most N slots in a mini-batch): each distinct state is
    encoded once (:func:`unique_rows`) and its pooled embedding shared by its samples, the same
    values and gradients as encoding every sample, at a fraction of the cost.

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
        layers = create_mlp(self.state_dim, -1, list(encoder_dims), activation_fn)
        last = encoder_dims[-1] if encoder_dims else self.state_dim
        super().__init__(observation_space, last + d_local + num_bs)
        self.local_dim = d_local
        self.encoder = nn.Sequential(*layers)

    def forward(self, observations: dict[str, th.Tensor]) -> th.Tensor:
        g = observations["global"]
        states = g[:, : self.num_agents * self.state_dim]
        groups = unique_rows(states)
        if groups is None:
            pooled = self.pool(states)
        else:
            # Every UAV of a swarm slot carries the same global state: encode it once.
            first, inverse = groups
            pooled = self.pool(states.index_select(0, first)).index_select(0, inverse)
        loads = g[:, self.num_agents * self.state_dim :]
        return th.cat([pooled, observations["local"], loads], dim=1)

    def grouped(self, observations: dict[str, th.Tensor]) -> GroupedFeatures | None:
        """:meth:`forward`'s features with each distinct global state's part kept once;
        ``None`` when no two samples share a global state (then :meth:`forward` serves).

        Columns ``[:E]`` and ``[E + D_local:]`` of the features (the pooled embedding and the
        loads) depend on ``obs["global"]`` alone, so a linear layer on the features can apply
        its weights on those columns once per distinct state (``MAPPOPolicy``'s grouped
        critic, departure 7).
        """
        g = observations["global"]
        groups = unique_rows(g)
        if groups is None:
            return None
        first, inverse = groups
        distinct = g.index_select(0, first)
        pooled = self.pool(distinct[:, : self.num_agents * self.state_dim])
        loads = distinct[:, self.num_agents * self.state_dim :]
        return GroupedFeatures(th.cat([pooled, loads], dim=1), observations["local"], inverse)

    @property
    def embedding_dim(self) -> int:
        """E, the width of the pooled embedding (the first columns of the features)."""
        return self.features_dim - self.num_bs - self.local_dim

    def pool(self, states: th.Tensor) -> th.Tensor:
        """(n, U * D_x) stacked agent states -> (n, encoder width), the mean of the encodings
        over the agents present: an all-zero state is an agent that is not there (a UAV on the
        ground in a changing swarm, an agent a PettingZoo env has not got), left out of the
        mean (the plain mean where every agent is present)."""
        x = states.reshape(-1, self.num_agents, self.state_dim)
        enc = self.encoder(x)
        present = x.ne(0).any(dim=-1)  # (n, U)
        if bool(present.all()):
            return enc.mean(dim=1)
        w = present.to(enc.dtype).unsqueeze(-1)
        return (enc * w).sum(dim=1) / w.sum(dim=1).clamp(min=1.0)


def unique_rows(x: th.Tensor) -> tuple[th.Tensor, th.Tensor] | None:
    """Group the bitwise-equal rows of a 2-D float tensor; ``None`` when all are distinct.

    Returns ``(first, inverse)``, indices with ``x[first][inverse]`` bitwise equal to ``x``, so
    a row-wise function of ``x`` is ``f(x[first])[inverse]``. Rows are grouped by a fixed random
    projection: all-distinct rows cost one pass over ``x`` and no comparison. The grouping is
    checked row by row; where two distinct rows share a key, an exact (slower) sort of the rows'
    bits groups them instead.
    """
    n = x.shape[0]
    if x.dim() != 2 or n < 2 or not x.is_floating_point():
        return None
    with th.no_grad():
        x = x.detach()
        # Elementwise product and row sum, not a matrix-vector product: BLAS gemv may sum
        # equal rows in different orders (by their position), a row reduction does not.
        key = (x * _projection(x.shape[1], x.dtype, x.device)).sum(dim=1)
        uniq, inverse = th.unique(key, return_inverse=True)
        if uniq.numel() == n:
            return None
        bits = _bits(x)
        first = _first_of_groups(inverse, uniq.numel())
        if not th.equal(bits.index_select(0, first.index_select(0, inverse)), bits):
            uniq, inverse = th.unique(bits, dim=0, return_inverse=True)
            if uniq.shape[0] == n:
                return None
            first = _first_of_groups(inverse, uniq.shape[0])
    return first, inverse


def _first_of_groups(inverse: th.Tensor, groups: int) -> th.Tensor:
    """(groups,) one row index per group of ``inverse``."""
    first = th.empty(groups, dtype=th.long, device=inverse.device)
    return first.scatter_(0, inverse, th.arange(inverse.numel(), device=inverse.device))


def _bits(x: th.Tensor) -> th.Tensor:
    """``x``'s bits as integers, as few as possible per row (for a fast exact comparison)."""
    same = {1: th.uint8, 2: th.int16, 4: th.int32, 8: th.int64}[x.element_size()]
    if x.element_size() < 8 and x.stride(-1) == 1:
        try:
            return x.view(th.int64)  # e.g. float32 rows of even length: half the comparisons
        except RuntimeError:
            pass
    return x.view(same)


_PROJECTIONS: dict[tuple[int, th.dtype, th.device], th.Tensor] = {}


def _projection(dim: int, dtype: th.dtype, device: th.device) -> th.Tensor:
    """A fixed pseudo-random (dim,) vector, one per (dim, dtype, device)."""
    key = (dim, dtype, device)
    if key not in _PROJECTIONS:
        gen = th.Generator().manual_seed(dim)
        _PROJECTIONS[key] = th.randn(dim, generator=gen, dtype=th.float64).to(device, dtype)
    return _PROJECTIONS[key]
