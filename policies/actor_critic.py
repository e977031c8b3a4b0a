"""MAPPO's actor-critic policy: shared masked actor on the local observation, centralized critic.

Departures from sb3-contrib's :class:`MaskableActorCriticPolicy`, each marked in the code:

1. the critic has its own features extractor *class* (the parent's
   ``share_features_extractor=False`` builds two instances of one class);
2. the actor and critic MLPs take inputs of different sizes (:class:`SplitMlpExtractor`);
3. optionally the value head predicts a normalized value and outputs it denormalized by a
   running :class:`ValueNormalizer` (as in the reference MAPPO implementation), whose
   statistics are buffers saved with the model.

4. for a MultiDiscrete action space, the parent's masked MultiCategorical computed on all
   heads at once (:class:`~policies.distributions.VectorizedMaskableMultiCategoricalDistribution`,
   the same values at a fraction of the cost);
5. the default Adam runs its fused implementation (one kernel per step instead of a dozen
   per parameter tensor: the same update up to float rounding), unless ``optimizer_kwargs``
   choose ``foreach`` or ``fused``;
6. optionally (``link_head_columns``, not in the paper) the link head's logits come from one
   small network shared by all BSs, applied to each BS's own observation columns
   (:class:`PerBSLinkHead`) instead of the parent's linear layer on the actor's latent;
7. with :class:`CentralCriticExtractor`, the critic's first layer applies its weights on the
   columns that a swarm slot's agents share (pooled embedding, BS loads) once per distinct
   global state (:meth:`SplitMlpExtractor.forward_critic_grouped`): the same values up to float
   rounding, for a tenth less arithmetic per update (``docs/PERFORMANCE.md``).
   ``grouped_critic=False`` computes it per sample, as the parent.

The action distribution is the parent's masked MultiCategorical: one masked categorical per
head (heading, link, MA shift — or per antenna), so the joint log-probability and entropy are
sums over heads (eqs. policy_factorize, masked_softmax).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from sb3_contrib.common.maskable.distributions import MaskableMultiCategoricalDistribution
from sb3_contrib.common.maskable.policies import MaskableActorCriticPolicy
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.preprocessing import preprocess_obs
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, create_mlp
from stable_baselines3.common.type_aliases import Schedule
from torch import nn
from torch.nn import functional as F

from policies.distributions import VectorizedMaskableMultiCategoricalDistribution
from policies.extractors import (
    LINK_HEAD,
    CentralCriticExtractor,
    GroupedFeatures,
    LocalExtractor,
)

__all__ = ["MAPPOPolicy", "PerBSLinkHead", "SplitMlpExtractor", "ValueNormalizer"]


class SplitMlpExtractor(nn.Module):
    """Actor and critic MLPs on inputs of different sizes (SB3's MlpExtractor needs one size).

    :param pi_dim: actor input size. :param vf_dim: critic input size.
    :param net_arch: ``dict(pi=[...], vf=[...])``.
    """

    def __init__(
        self,
        pi_dim: int,
        vf_dim: int,
        net_arch: dict[str, list[int]],
        activation_fn: type[nn.Module],
        pass_features: bool = False,
    ) -> None:
        super().__init__()
        pi, vf = list(net_arch["pi"]), list(net_arch["vf"])
        self.policy_net = nn.Sequential(*create_mlp(pi_dim, -1, pi, activation_fn))
        self.value_net = nn.Sequential(*create_mlp(vf_dim, -1, vf, activation_fn))
        self.pass_features = pass_features
        """The actor's latent is followed by its input features (for :class:`PerBSLinkHead`)."""
        self.latent_dim_pi = (pi[-1] if pi else pi_dim) + (pi_dim if pass_features else 0)
        self.latent_dim_vf = vf[-1] if vf else vf_dim

    def forward(self, features: tuple[th.Tensor, th.Tensor]) -> tuple[th.Tensor, th.Tensor]:
        pi, vf = features
        return self.forward_actor(pi), self.forward_critic(vf)

    def forward_actor(self, features: th.Tensor) -> th.Tensor:
        if self.pass_features:
            return th.cat([self.policy_net(features), features], dim=1)
        return self.policy_net(features)

    def forward_critic(self, features: th.Tensor) -> th.Tensor:
        return self.value_net(features)

    def forward_critic_grouped(self, features: GroupedFeatures, embedding_dim: int) -> th.Tensor:
        """:meth:`forward_critic` of features given as :class:`GroupedFeatures` (columns
        ``[shared[:, :E], local, shared[:, E:]]``, ``E = embedding_dim``).

        The first linear layer's weights on the shared columns multiply each distinct row of
        ``features.shared`` once; the result is gathered for the samples and added to the
        local columns' product: ``W x + b = W_s s + W_l l + b``, the same value up to float
        rounding (the sum's order) with the shared part's arithmetic done once per group.
        """
        first = self.value_net[0] if len(self.value_net) else None
        if not isinstance(first, nn.Linear):  # no hidden critic layer: nothing to share
            shared = features.shared.index_select(0, features.inverse)
            e = embedding_dim
            full = th.cat([shared[:, :e], features.local, shared[:, e:]], dim=1)
            return self.forward_critic(full)
        e, d = embedding_dim, features.local.shape[1]
        w = first.weight
        w_shared = th.cat([w[:, :e], w[:, e + d :]], dim=1)
        hidden = F.linear(features.shared, w_shared).index_select(0, features.inverse)
        hidden = hidden + F.linear(features.local, w[:, e : e + d], first.bias)
        return self.value_net[1:](hidden)


class PerBSLinkHead(nn.Module):
    """Action logits whose link head scores every BS with one shared network (departure 6).

    The input is the actor's latent followed by its raw local observation
    (``SplitMlpExtractor(pass_features=True)``). The logits of the other heads are a linear
    layer of the latent, as the parent's action net; the link logit of BS ``b`` is
    ``score([obs[columns[b]], onehot(b), W latent])``: the same small MLP for every BS, on the
    BS's own features (``SwarmEnv.link_feature_columns``: its gains, whether it is the current
    link, its load), the BS's identity and a projection of the latent. A rule such as "the
    stronger, less loaded BS" is then one function of a BS's features, not one per BS and
    position, which is what has to carry over to layouts not seen in training.

    :param latent_dim: width of the actor's latent. :param action_dims: the MultiDiscrete
        sizes. :param link_index: which head is the link head. :param columns: (B, F) columns.
    :param hidden: width of the shared scoring MLP. :param context: width of the latent's
        projection.
    """

    columns: th.Tensor
    identity: th.Tensor

    def __init__(
        self,
        latent_dim: int,
        action_dims: list[int],
        link_index: int,
        columns: list[list[int]],
        hidden: int = 64,
        context: int = 32,
    ) -> None:
        super().__init__()
        self.latent_dim = latent_dim
        self.num_bs = len(columns)
        if action_dims[link_index] != self.num_bs:
            raise ValueError(
                f"link head of size {action_dims[link_index]} but columns for {self.num_bs} BSs"
            )
        self.start = int(sum(action_dims[:link_index]))
        self.register_buffer("columns", th.as_tensor(columns, dtype=th.long), persistent=False)
        self.register_buffer("identity", th.eye(self.num_bs), persistent=False)
        self.others = nn.Linear(latent_dim, int(sum(action_dims)) - self.num_bs)
        self.context = nn.Linear(latent_dim, context)
        width = self.columns.shape[1] + self.num_bs + context
        hidden_layer, out_layer = nn.Linear(width, hidden), nn.Linear(hidden, 1)
        self.score = nn.Sequential(hidden_layer, nn.Tanh(), out_layer)
        # As the parent's action net: orthogonal, small final gains (near-uniform start).
        layers = ((self.others, 0.01), (self.context, 1.0), (hidden_layer, 1.0), (out_layer, 0.01))
        for layer, gain in layers:
            nn.init.orthogonal_(layer.weight, gain=gain)
            nn.init.zeros_(layer.bias)

    def forward(self, x: th.Tensor) -> th.Tensor:
        latent, obs = x[:, : self.latent_dim], x[:, self.latent_dim :]
        n = x.shape[0]
        own = obs[:, self.columns]  # (n, B, F)
        ctx = self.context(latent).unsqueeze(1).expand(n, self.num_bs, -1)
        ident = self.identity.unsqueeze(0).expand(n, -1, -1)
        link = self.score(th.cat([own, ident, ctx], dim=2)).squeeze(2)  # (n, B)
        rest = self.others(latent)
        return th.cat([rest[:, : self.start], link, rest[:, self.start :]], dim=1)


class ValueNormalizer(nn.Module):
    """Running mean/std of value targets with debiased exponential averages (MAPPO's ValueNorm).

    :param beta: averaging weight of the past (0.99999 in the reference implementation).
    :param min_var: floor of the variance estimate.
    """

    running_mean: th.Tensor
    running_mean_sq: th.Tensor
    debiasing: th.Tensor
    """The buffers (registered in ``__init__``, saved with the model)."""

    def __init__(self, beta: float = 0.99999, min_var: float = 1e-2) -> None:
        super().__init__()
        self.beta, self.min_var = beta, min_var
        self.register_buffer("running_mean", th.zeros(()))
        self.register_buffer("running_mean_sq", th.zeros(()))
        self.register_buffer("debiasing", th.zeros(()))

    def stats(self) -> tuple[th.Tensor, th.Tensor]:
        """Current (mean, std); (0, 1) before the first update."""
        if float(self.debiasing) == 0.0:
            return th.zeros(()), th.ones(())
        d = self.debiasing.clamp(min=1e-5)
        mean = self.running_mean / d
        var = (self.running_mean_sq / d - mean**2).clamp(min=self.min_var)
        return mean, var.sqrt()

    @th.no_grad()
    def update(self, targets: th.Tensor) -> None:
        """Fold a batch of value targets into the running statistics."""
        x = targets.detach().to(self.running_mean.dtype).flatten()
        w = self.beta
        self.running_mean.mul_(w).add_((1 - w) * x.mean())
        self.running_mean_sq.mul_(w).add_((1 - w) * (x**2).mean())
        self.debiasing.mul_(w).add_(1 - w)

    def normalize(
        self, x: th.Tensor, stats: tuple[th.Tensor, th.Tensor] | None = None
    ) -> th.Tensor:
        """``(x - mean) / std``; ``stats``: the current :meth:`stats`, when already known."""
        mean, std = self.stats() if stats is None else stats
        return (x - mean.to(x)) / std.to(x)

    def denormalize(self, x: th.Tensor) -> th.Tensor:
        mean, std = self.stats()
        return x * std.to(x) + mean.to(x)


class _DenormalizedValueHead(nn.Module):
    """Linear value head whose output is denormalized (departure 3)."""

    def __init__(self, linear: nn.Linear, normalizer: ValueNormalizer) -> None:
        super().__init__()
        self.linear = linear
        self.normalizer = normalizer

    def forward(self, latent: th.Tensor) -> th.Tensor:
        return self.normalizer.denormalize(self.linear(latent))


class MAPPOPolicy(MaskableActorCriticPolicy):
    """Masked MultiDiscrete actor on ``obs["local"]``, critic on ``obs["global"]``.

    :param critic_extractor_class: features extractor of the critic
        (:class:`CentralCriticExtractor` for MAPPO, :class:`LocalExtractor` for IPPO).
    :param critic_extractor_kwargs: its keyword arguments (e.g. ``num_agents``, ``num_bs``).
    :param value_normalization: predict normalized values (:class:`ValueNormalizer`).
    :param link_head_columns: (B, F) columns of ``obs["local"]`` per BS: the link head is a
        :class:`PerBSLinkHead` on them (None: the parent's linear action net).
    :param grouped_critic: the critic's first layer once per distinct global state
        (departure 7; False: per sample, as the parent).
    Other parameters as :class:`MaskableActorCriticPolicy`; ``net_arch`` defaults to the
    paper's ``dict(pi=[128, 128], vf=[256, 256, 256])`` and ``activation_fn`` to Tanh.
    """

    def __init__(
        self,
        observation_space: spaces.Dict,
        action_space: spaces.Space[Any],
        lr_schedule: Schedule,
        net_arch: dict[str, list[int]] | None = None,
        activation_fn: type[nn.Module] = nn.Tanh,
        *args: Any,
        critic_extractor_class: type[BaseFeaturesExtractor] = CentralCriticExtractor,
        critic_extractor_kwargs: dict[str, Any] | None = None,
        value_normalization: bool = True,
        link_head_columns: list[list[int]] | None = None,
        grouped_critic: bool = True,
        **kwargs: Any,
    ) -> None:
        self.link_head_columns = link_head_columns
        self.grouped_critic = grouped_critic
        self.critic_extractor_class = critic_extractor_class
        self.critic_extractor_kwargs = critic_extractor_kwargs or {}
        self.value_normalization = value_normalization
        kwargs.setdefault("features_extractor_class", LocalExtractor)
        # Departure 1: actor and critic never share an extractor.
        kwargs["share_features_extractor"] = False
        super().__init__(
            observation_space,
            action_space,
            lr_schedule,
            net_arch or {"pi": [128, 128], "vf": [256, 256, 256]},
            activation_fn,
            *args,
            **kwargs,
        )

    def _build(self, lr_schedule: Schedule) -> None:
        # Departure 1: replace the parent's second actor-class extractor by the critic's.
        self.vf_features_extractor = self.critic_extractor_class(
            self.observation_space, **self.critic_extractor_kwargs
        )
        if type(self.action_dist) is MaskableMultiCategoricalDistribution:
            # Departure 4: the same distribution, vectorized over the heads (its action_net,
            # built by the parent from it, is the parent's: same parameters and saved model).
            self.action_dist = VectorizedMaskableMultiCategoricalDistribution(
                self.action_dist.action_dims
            )
        super()._build(lr_schedule)
        if self.link_head_columns is not None:
            # Departure 6: the action net with a shared per-BS link head, and the parent's
            # optimizer on the parameters it now has.
            if not isinstance(self.action_space, spaces.MultiDiscrete):
                raise ValueError("link_head_columns needs a MultiDiscrete action space")
            latent = self.mlp_extractor.latent_dim_pi - self.pi_features_extractor.features_dim
            self.action_net = PerBSLinkHead(
                latent,
                [int(n) for n in self.action_space.nvec],
                LINK_HEAD,
                self.link_head_columns,
            )
            self.optimizer = self.optimizer_class(  # type: ignore[call-arg]
                self.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs
            )
        if (
            type(self.optimizer) is th.optim.Adam
            and self.optimizer_kwargs.get("foreach") is None
            and self.optimizer_kwargs.get("fused") is None
        ):
            # Departure 5: the parent's optimizer, fused (constructor parameters unchanged).
            self.optimizer = th.optim.Adam(
                self.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs, fused=True
            )
        if self.value_normalization:
            # Departure 3: wrap the value head (after the parent's orthogonal init).
            self.value_normalizer: ValueNormalizer | None = ValueNormalizer()
            # Same parameters (the normalizer holds buffers only): the optimizer is unchanged.
            # The ignore: SB3 types value_net as the nn.Linear it builds; any module serves.
            self.value_net = _DenormalizedValueHead(self.value_net, self.value_normalizer)  # type: ignore[assignment]
        else:
            self.value_normalizer = None

    def _build_mlp_extractor(self) -> None:
        # Departure 2: the two MLPs have different input sizes.
        if not isinstance(self.net_arch, dict):
            raise ValueError("MAPPOPolicy needs net_arch=dict(pi=[...], vf=[...])")
        self.mlp_extractor = SplitMlpExtractor(  # type: ignore[assignment]
            self.pi_features_extractor.features_dim,
            self.vf_features_extractor.features_dim,
            self.net_arch,
            self.activation_fn,
            pass_features=self.link_head_columns is not None,
        )

    # ------------------------------------------------------------------ departure 7
    # The parent's forward, evaluate_actions and predict_values, with the critic's latent from
    # _latent_vf (grouped first layer) and the actor's from _latent_pi.

    def _latent_pi(self, obs: Any) -> th.Tensor:
        features = BasePolicy.extract_features(self, obs, self.pi_features_extractor)
        return self.mlp_extractor.forward_actor(features)

    def _latent_vf(self, obs: Any) -> th.Tensor:
        extractor = self.vf_features_extractor
        if self.grouped_critic and isinstance(extractor, CentralCriticExtractor):
            preprocessed = preprocess_obs(obs, self.observation_space, self.normalize_images)
            assert isinstance(preprocessed, dict)  # a Dict observation space
            grouped = extractor.grouped(preprocessed)
            if grouped is not None:
                mlp = self.mlp_extractor
                assert isinstance(mlp, SplitMlpExtractor)  # _build_mlp_extractor's
                return mlp.forward_critic_grouped(grouped, extractor.embedding_dim)
            return self.mlp_extractor.forward_critic(extractor(preprocessed))
        features = BasePolicy.extract_features(self, obs, extractor)
        return self.mlp_extractor.forward_critic(features)

    def forward(
        self, obs: Any, deterministic: bool = False, action_masks: np.ndarray | None = None
    ) -> tuple[th.Tensor, th.Tensor, th.Tensor]:
        values = self.value_net(self._latent_vf(obs))
        distribution = self._get_action_dist_from_latent(self._latent_pi(obs))
        if action_masks is not None:
            distribution.apply_masking(action_masks)
        actions = distribution.get_actions(deterministic=deterministic)
        log_prob = distribution.log_prob(actions)
        actions = actions.reshape((-1, *self.action_space.shape))  # type: ignore[misc]
        return actions, values, log_prob

    def evaluate_actions(
        self, obs: Any, actions: th.Tensor, action_masks: th.Tensor | None = None
    ) -> tuple[th.Tensor, th.Tensor, th.Tensor | None]:
        distribution = self._get_action_dist_from_latent(self._latent_pi(obs))
        if action_masks is not None:
            distribution.apply_masking(action_masks)
        log_prob = distribution.log_prob(actions)
        values = self.value_net(self._latent_vf(obs))
        return values, log_prob, distribution.entropy()

    def predict_values(self, obs: Any) -> th.Tensor:
        return self.value_net(self._latent_vf(obs))

    def evaluate_actions_per_head(
        self, obs: Any, actions: th.Tensor, action_masks: th.Tensor | None = None
    ) -> tuple[th.Tensor, th.Tensor, th.Tensor | None]:
        """:meth:`evaluate_actions` with the log-probability of each action head apart:
        ``(values, (batch, heads) log-probabilities, entropy)`` (per-head credit,
        ``MAPPO(myopic_heads=True)`` or ``MAPPO(team_heads=True)``)."""
        latent_pi, latent_vf = self._latent_pi(obs), self._latent_vf(obs)
        distribution = self._get_action_dist_from_latent(latent_pi)
        if action_masks is not None:
            distribution.apply_masking(action_masks)
        head_log_probs = distribution.head_log_probs(actions)  # type: ignore[attr-defined]
        return self.value_net(latent_vf), head_log_probs, distribution.entropy()

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            critic_extractor_class=self.critic_extractor_class,
            critic_extractor_kwargs=self.critic_extractor_kwargs,
            value_normalization=self.value_normalization,
            link_head_columns=self.link_head_columns,
            grouped_critic=self.grouped_critic,
        )
        return data
