"""MADDPG's networks: a shared masked actor on the local observation, centralized Q-critics.

Shapes, batch first: ``B`` swarm rows (or ``n`` agents at execution), ``U`` agents,
``A = sum(nvec)`` one-hot width of a MultiDiscrete action (``[K_dir, B, G, G, G, G]`` in the
per-antenna mode, Sec. V-B's "full" actor), ``D_x`` per-agent state of the global state.

* :class:`SharedActor` — ``o_u -> logits (A,)``, one logits head per action dimension, one set
  of parameters for every UAV (parameter sharing). Masked-out values get logit
  :data:`HUGE_NEG`: probability exactly 0, finite gradients.
* :class:`CentralQCritic` — ``Q_i(s, a_1, ..., a_U)`` for every agent ``i`` at once. A shared
  encoder embeds each agent's ``(x_v, onehot(a_v))``; the embeddings are mean-pooled
  (invariant to the agents' order, as MAPPO's :class:`~policies.extractors.CentralCriticExtractor`);
  the head reads ``[pool, o_i, onehot(a_i), BS loads]``, so each agent has its own Q.
* :class:`MADDPGPolicy` — actor, critic and their targets, in SB3's ``TD3Policy`` layout, with
  sb3-contrib's masked ``predict(..., action_masks=...)``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch as th
import torch.nn.functional as F
from gymnasium import spaces
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.torch_layers import create_mlp
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
from torch import nn

from policies.extractors import LocalExtractor, global_state_layout

__all__ = [
    "HUGE_NEG",
    "CentralQCritic",
    "MADDPGPolicy",
    "SharedActor",
    "gumbel_softmax_heads",
    "mask_logits",
    "masked_argmax",
    "one_hot_actions",
    "sample_masked",
]

HUGE_NEG = -1e8
"""Logit of a masked-out value (as sb3-contrib's ``MaskableCategorical``): ``exp`` underflows to
exactly 0 in float32, and unlike ``-inf`` no ``inf - inf`` NaN reaches the gradients."""


# ---------------------------------------------------------------------- masked discrete heads


def mask_logits(logits: th.Tensor, masks: th.Tensor | None) -> th.Tensor:
    """(..., A) logits with the values ``masks`` forbids set to :data:`HUGE_NEG`."""
    if masks is None:
        return logits
    return logits.masked_fill(~masks.bool(), HUGE_NEG)


def _heads(x: th.Tensor, nvec: list[int]) -> tuple[th.Tensor, ...]:
    return th.split(x, nvec, dim=-1)


def masked_argmax(logits: th.Tensor, nvec: list[int]) -> th.Tensor:
    """(..., len(nvec)) int64: the mode of every head of (masked) ``logits`` (..., A)."""
    return th.stack([h.argmax(-1) for h in _heads(logits, nvec)], dim=-1)


def sample_masked(logits: th.Tensor, nvec: list[int]) -> th.Tensor:
    """(..., len(nvec)) int64 samples of every head's categorical (Gumbel-max trick)."""
    gumbel = -th.empty_like(logits).exponential_().log()
    return masked_argmax(logits + gumbel, nvec)


def one_hot_actions(actions: th.Tensor, nvec: list[int]) -> th.Tensor:
    """(..., A) float one-hot encoding of (..., len(nvec)) sub-actions."""
    return th.cat(
        [F.one_hot(actions[..., d].long(), n).float() for d, n in enumerate(nvec)], dim=-1
    )


def gumbel_softmax_heads(logits: th.Tensor, nvec: list[int], temperature: float) -> th.Tensor:
    """(..., A) straight-through Gumbel-softmax sample of every head (Jang et al. 2017).

    The forward value is a hard one-hot sample of each head's categorical; the gradient is
    that of the relaxed ``softmax((logits + g) / temperature)``. As ``F.gumbel_softmax(...,
    hard=True)`` per head, with one noise draw for all heads.
    """
    gumbel = -th.empty_like(logits).exponential_().log()
    y = (logits + gumbel) / temperature
    soft = th.cat([th.softmax(h, dim=-1) for h in _heads(y, nvec)], dim=-1)
    hard = one_hot_actions(masked_argmax(y, nvec), nvec)
    return hard - soft.detach() + soft


def heads_entropy(logits: th.Tensor, nvec: list[int]) -> th.Tensor:
    """(...,) sum over heads of the entropy of each (masked) categorical [nat]."""
    out = th.zeros(logits.shape[:-1], device=logits.device)
    for h in _heads(logits, nvec):
        logp = th.log_softmax(h, dim=-1)
        out = out - (logp.exp() * logp).sum(-1)
    return out


# ---------------------------------------------------------------------- networks


class SharedActor(nn.Module):
    """Decentralized actor ``mu(o_u)``: logits of every head from ``obs["local"]`` only.

    :param observation_space: the per-agent Dict space (``"local"`` is read).
    :param nvec: sizes of the MultiDiscrete dimensions.
    :param net_arch: hidden widths.
    :param activation_fn: hidden activation.
    """

    optimizer: th.optim.Optimizer
    """Set by :class:`MADDPGPolicy` (each network has its own)."""

    def __init__(
        self,
        observation_space: spaces.Dict,
        nvec: list[int],
        net_arch: list[int],
        activation_fn: type[nn.Module],
    ) -> None:
        super().__init__()
        self.nvec = list(nvec)
        self.features_extractor = LocalExtractor(observation_space)
        d_local = self.features_extractor.features_dim
        self.latent = nn.Sequential(*create_mlp(d_local, -1, net_arch, activation_fn))
        self.logits_net = nn.Linear(net_arch[-1] if net_arch else d_local, sum(self.nvec))

    def forward(self, obs: PyTorchObs) -> th.Tensor:
        """(..., A) unmasked logits; ``obs["local"]`` is (..., D_local)."""
        assert isinstance(obs, dict)
        return self.logits_net(self.latent(self.features_extractor(obs)))


class CentralQCritic(nn.Module):
    """Centralized, agent-specific ``Q_i(s, a)`` for all ``U`` agents, permutation-equivariant.

    Inputs: ``obs["global"]`` (B, U * D_x + num_bs) (every agent's state ``x_v`` in a fixed
    order, then the BS loads), ``obs["local"]`` (B, U, D_local) and the one-hot joint action
    (B, U, A). Permuting the agents (their state blocks, local rows and actions together)
    permutes the output the same way.

    :param observation_space: the per-agent Dict space.
    :param nvec: sizes of the MultiDiscrete dimensions.
    :param num_agents: U. :param num_bs: B, loads at the end of the global state.
    :param encoder_dims: widths of the per-agent ``(x_v, a_v)`` encoder.
    :param net_arch: widths of the Q head.
    :param activation_fn: hidden activation.
    """

    optimizer: th.optim.Optimizer
    """Set by :class:`MADDPGPolicy` (each network has its own)."""

    def __init__(
        self,
        observation_space: spaces.Dict,
        nvec: list[int],
        num_agents: int,
        num_bs: int,
        encoder_dims: list[int],
        net_arch: list[int],
        activation_fn: type[nn.Module],
    ) -> None:
        super().__init__()
        self.state_dim, d_local = global_state_layout(observation_space, num_agents, num_bs)
        self.num_agents, self.num_bs = num_agents, num_bs
        action_dim = int(sum(nvec))
        enc_in = self.state_dim + action_dim
        self.encoder = nn.Sequential(*create_mlp(enc_in, -1, encoder_dims, activation_fn))
        head_in = (encoder_dims[-1] if encoder_dims else enc_in) + d_local + action_dim + num_bs
        head = nn.Sequential(*create_mlp(head_in, -1, net_arch, activation_fn))
        # Hidden layers and output in two levels (q_net.0.*, q_net.1.*), the saved models' keys.
        self.q_net = nn.Sequential(head, nn.Linear(net_arch[-1] if net_arch else head_in, 1))

    def _split(self, obs: PyTorchObs) -> tuple[th.Tensor, th.Tensor, th.Tensor]:
        assert isinstance(obs, dict)
        g = obs["global"]
        n = self.num_agents * self.state_dim
        states = g[:, :n].reshape(-1, self.num_agents, self.state_dim)
        return states, obs["local"], g[:, n:]

    def encode(self, states: th.Tensor, actions: th.Tensor) -> th.Tensor:
        """(B, U, H) embeddings of every agent's state (B, U, D_x) and one-hot action."""
        return self.encoder(th.cat([states, actions], dim=-1))

    def _head(
        self, pooled: th.Tensor, local: th.Tensor, own: th.Tensor, loads: th.Tensor
    ) -> th.Tensor:
        loads = loads[:, None].expand(-1, self.num_agents, -1)
        return self.q_net(th.cat([pooled, local, own, loads], dim=-1)).squeeze(-1)

    def forward(self, obs: PyTorchObs, actions: th.Tensor) -> th.Tensor:
        """(B, U) ``Q_i(s, a_1..a_U)`` of the one-hot joint action ``actions`` (B, U, A)."""
        states, local, loads = self._split(obs)
        pooled = self.encode(states, actions).mean(dim=1, keepdim=True)
        return self._head(pooled.expand(-1, self.num_agents, -1), local, actions, loads)

    def q_own_action(self, obs: PyTorchObs, actions: th.Tensor, own: th.Tensor) -> th.Tensor:
        """(B, U) ``Q_i(s, a_1..own_i..a_U)``: agent ``i``'s action replaced by ``own[:, i]``.

        MADDPG's actor gradient for agent ``i`` takes the other agents' actions from the
        buffer. With mean pooling, replacing one agent's action only swaps its own term of the
        pool, so all ``U`` replacements cost two encoder passes, not ``U``.
        """
        states, local, loads = self._split(obs)
        with th.no_grad():  # the buffer's actions do not depend on the actor
            enc_buf = self.encode(states, actions)
        enc_own = self.encode(states, own)
        pooled = (enc_buf.sum(dim=1, keepdim=True) - enc_buf + enc_own) / self.num_agents
        return self._head(pooled, local, own, loads)


# ---------------------------------------------------------------------- policy


class MADDPGPolicy(BasePolicy):
    """Shared masked actor, centralized Q-critic and their target networks (MADDPG-CSI).

    :param observation_space: per-agent Dict ``{"local", "global"}``.
    :param action_space: per-agent MultiDiscrete.
    :param lr_schedule: the actor's learning rate schedule (the critic's is set by
        :class:`~policies.maddpg.MADDPG`).
    :param net_arch: ``dict(pi=[...], qf=[...])``, actor and Q-head widths; default the
        paper's MAPPO sizes ``pi=[128, 128]``, ``qf=[256, 256, 256]``.
    :param activation_fn: hidden activation (ReLU, as Lowe et al. 2017).
    :param num_agents: U. :param num_bs: B (BS loads at the end of the global state).
    :param encoder_dims: widths of the critic's per-agent ``(state, action)`` encoder.
    :param optimizer_class: optimizer of actor and critic.
    :param optimizer_kwargs: its extra keyword arguments.
    """

    action_space: spaces.MultiDiscrete
    actor: SharedActor
    actor_target: SharedActor
    critic: CentralQCritic
    critic_target: CentralQCritic

    def __init__(
        self,
        observation_space: spaces.Dict,
        action_space: spaces.MultiDiscrete,
        lr_schedule: Schedule,
        net_arch: dict[str, list[int]] | None = None,
        activation_fn: type[nn.Module] = nn.ReLU,
        num_agents: int = 1,
        num_bs: int = 0,
        encoder_dims: tuple[int, ...] = (128, 128),
        optimizer_class: type[th.optim.Optimizer] = th.optim.Adam,
        optimizer_kwargs: dict[str, Any] | None = None,
    ) -> None:
        if not isinstance(action_space, spaces.MultiDiscrete):
            raise TypeError(f"MADDPGPolicy needs a MultiDiscrete action space, got {action_space}")
        super().__init__(
            observation_space,
            action_space,
            optimizer_class=optimizer_class,
            optimizer_kwargs=optimizer_kwargs,
            normalize_images=False,
        )
        self.net_arch = net_arch or {"pi": [128, 128], "qf": [256, 256, 256]}
        self.activation_fn = activation_fn
        self.num_agents, self.num_bs = num_agents, num_bs
        self.encoder_dims = tuple(encoder_dims)
        self.nvec = [int(n) for n in action_space.nvec]
        self._build(lr_schedule)

    def _build(self, lr_schedule: Schedule) -> None:
        def actor() -> SharedActor:
            return SharedActor(
                self.observation_space,  # type: ignore[arg-type]
                self.nvec,
                list(self.net_arch["pi"]),
                self.activation_fn,
            )

        def critic() -> CentralQCritic:
            return CentralQCritic(
                self.observation_space,  # type: ignore[arg-type]
                self.nvec,
                self.num_agents,
                self.num_bs,
                list(self.encoder_dims),
                list(self.net_arch["qf"]),
                self.activation_fn,
            )

        self.actor, self.actor_target = actor(), actor()
        self.critic, self.critic_target = critic(), critic()
        for net, target in ((self.actor, self.actor_target), (self.critic, self.critic_target)):
            target.load_state_dict(net.state_dict())
            target.requires_grad_(False)  # moved by polyak updates only
            target.train(False)
            # The ignore, as SB3's own: torch's base Optimizer takes no lr, its subclasses do.
            net.optimizer = self.optimizer_class(  # type: ignore[call-arg]
                net.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs
            )

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            net_arch=self.net_arch,
            activation_fn=self.activation_fn,
            num_agents=self.num_agents,
            num_bs=self.num_bs,
            encoder_dims=self.encoder_dims,
            optimizer_class=self.optimizer_class,
            optimizer_kwargs=self.optimizer_kwargs,
        )
        return data

    def set_training_mode(self, mode: bool) -> None:
        """Train mode for actor and critic; the targets stay in eval mode (as TD3Policy)."""
        self.actor.train(mode)
        self.critic.train(mode)
        self.training = mode

    def forward(self, obs: PyTorchObs, deterministic: bool = False) -> th.Tensor:
        return self._predict(obs, deterministic=deterministic)

    def _predict(
        self,
        observation: PyTorchObs,
        deterministic: bool = False,
        action_masks: th.Tensor | None = None,
    ) -> th.Tensor:
        """(n, len(nvec)) actions: the masked mode, or a sample of the masked categoricals."""
        logits = mask_logits(self.actor(observation), action_masks)
        return (
            masked_argmax(logits, self.nvec) if deterministic else sample_masked(logits, self.nvec)
        )

    def predict(
        self,
        observation: np.ndarray | dict[str, np.ndarray],
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
        action_masks: np.ndarray | None = None,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        """sb3-contrib's ``MaskableActorCriticPolicy.predict``: masks in the flattened layout,
        ``(n, sum(nvec))`` (or ``(sum(nvec),)`` for one observation)."""
        del episode_start
        self.set_training_mode(False)
        obs_tensor, vectorized_env = self.obs_to_tensor(observation)
        masks = None
        if action_masks is not None:
            masks = th.as_tensor(np.asarray(action_masks), device=self.device)
            masks = masks.reshape(-1, sum(self.nvec)).bool()
        with th.no_grad():
            actions = self._predict(obs_tensor, deterministic=deterministic, action_masks=masks)
        out = actions.cpu().numpy().reshape((-1, *self.action_space.shape))
        if not vectorized_env:
            out = out.squeeze(axis=0)
        return out, state
