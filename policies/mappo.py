"""MAPPO (Sec. IV-B, Algorithm 1) and IPPO on sb3-contrib's MaskablePPO.

``MAPPO`` is :class:`sb3_contrib.MaskablePPO` with :class:`~policies.actor_critic.MAPPOPolicy`
(shared masked actor on the local observation, permutation-invariant centralized critic) and
one overridden hook, :meth:`MAPPO.train`, copied from MaskablePPO 2.x because no smaller hook
exposes the value loss. Its departures, each marked ``# MAPPO:`` in the code:

1. clipped value loss ``max((V - V^)^2, (V_clip - V^)^2)`` (eq. vf), where SB3 uses the
   clipped prediction alone;
2. with value normalization, the value loss (and its clipping) in normalized units, the
   running statistics updated once per rollout with its returns;
3. KL early stop after an epoch whose mean approximate KL exceeds ``target_kl`` (Algorithm 1),
   where SB3 stops inside an epoch at ``1.5 * target_kl``;
4. SB3's guard against normalizing a single-sample advantage batch (lost in sb3-contrib);
5. an option, ``myopic_heads=True`` (not in the paper; ``train.myopic_heads``): per-head
   credit. The heading head keeps the GAE(lambda) advantage; the link and MA heads, whose
   choice acts on the slot it is made in, get the one-step TD residual
   ``delta_t = r_t + gamma V(s_{t+1}) - V(s_t)`` (GAE with lambda = 0, recovered exactly from
   the stored advantages), and the clipped surrogate is the sum of one per head, each with its
   own ratio. Off by default: the default update is the one above, unchanged;
6. an option, ``team_heads=True`` (not in the paper; ``train.team_heads``): the same per-head
   surrogates, with the link and MA heads on the team's credit. Their advantage is the mean
   over the VecEnv's sub-environments (on ``SwarmVecEnv``, the swarm's UAVs) of the agents'
   GAE advantages at the same step. With the hybrid reward
   ``r_u = beta r_ind,u + (1 - beta) mean_v r_ind,v`` the agents' rewards average to the team
   reward and GAE is linear in rewards and values, so this mean is exactly the GAE(lambda)
   advantage of the team reward with the agents' mean value as its baseline: no second critic.
   The heading head keeps the UAV's own hybrid advantage. A link choice shares a BS's power
   and interference with the UAVs it joins, which the individual term does not charge;
   a heading mostly changes the UAV's own channel, which the team term dilutes by ``1/U``;
7. samples of an inactive sub-environment are left out of the update: a row of the buffer
   whose action mask allows nothing at all (:func:`active_samples`) is an agent that had
   left the episode or not yet joined it (:class:`~policies.wrappers.ParallelEnvVec` keeps
   the VecEnv's width that way). Such rows are dropped from every minibatch before the
   policy sees them, and from the value-normalization statistics and the explained
   variance, so they contribute no loss and no gradient. A buffer without such rows (the
   swarm's, always) takes the default update unchanged.

``IPPO`` is MAPPO with a decentralized critic on the local observation.
"""

from __future__ import annotations

from typing import Any, ClassVar, TypeVar

import numpy as np
import torch as th
from gymnasium import spaces
from numpy.typing import NDArray
from sb3_contrib import MaskablePPO
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv
from stable_baselines3.common.utils import explained_variance

from policies.actor_critic import MAPPOPolicy
from policies.extractors import CentralCriticExtractor, LocalExtractor, with_swarm_dims

__all__ = [
    "IPPO",
    "MAPPO",
    "active_samples",
    "clipped_value_loss",
    "select_samples",
    "td_residuals",
    "team_advantages",
]

SamplesT = TypeVar("SamplesT", bound=tuple[Any, ...])


def td_residuals(
    advantages: np.ndarray, episode_starts: np.ndarray, gamma: float, gae_lambda: float
) -> np.ndarray:
    """The one-step TD residuals ``delta_t`` behind GAE(lambda) advantages (n_steps, n_envs).

    Inverts SB3's recursion ``A_t = delta_t + gamma lambda (1 - start_{t+1}) A_{t+1}``; the
    last step's advantage is its residual. Equal to GAE with ``lambda = 0``.
    """
    delta = np.array(advantages, dtype=np.float64, copy=True)
    delta[:-1] -= gamma * gae_lambda * (1.0 - episode_starts[1:]) * advantages[1:]
    return delta


def team_advantages(advantages: np.ndarray) -> np.ndarray:
    """The team's advantage (n_steps, n_envs): every agent's GAE advantage replaced by the
    mean over the agents (sub-environments) at the same step.

    With rewards ``r_u = beta r_ind,u + (1 - beta) mean_v r_ind,v`` the mean of the agents'
    rewards is the team reward ``mean_v r_ind,v``, and GAE is linear in the rewards and the
    values, so the mean of the agents' GAE advantages is the team reward's GAE advantage
    with the agents' mean value as its baseline (MAPPO departure 6).
    """
    adv = np.asarray(advantages, dtype=np.float64)
    return np.broadcast_to(adv.mean(axis=1, keepdims=True), adv.shape).copy()


def clipped_value_loss(
    values: th.Tensor, old_values: th.Tensor, targets: th.Tensor, clip_range_vf: float | None
) -> th.Tensor:
    """eq. vf: ``E[max((V - V^)^2, (V_old + clip(V - V_old, -xi, xi) - V^)^2)]``.

    With ``clip_range_vf=None`` the plain squared error.
    """
    unclipped = (values - targets) ** 2
    if clip_range_vf is None:
        return unclipped.mean()
    clipped = old_values + th.clamp(values - old_values, -clip_range_vf, clip_range_vf)
    return th.max(unclipped, (clipped - targets) ** 2).mean()


def active_samples(action_masks: np.ndarray) -> NDArray[np.bool_] | None:
    """Which samples of a rollout buffer's ``action_masks`` (..., sum(nvec)) were taken by an
    acting agent: bool (...), False where the mask allows no action at all (departure 7);
    ``None`` when every sample is active.

    An acting agent always has an allowed action, so an all-False row can only be an inactive
    sub-environment's (an agent that left the episode or has not joined it yet).
    """
    active = np.asarray(np.asarray(action_masks).any(axis=-1), dtype=bool)
    return None if active.all() else active


def select_samples(samples: SamplesT, keep: th.Tensor) -> SamplesT:
    """The minibatch ``samples`` (a buffer's NamedTuple) restricted to the rows ``keep``
    (n,) bool, for departure 7.

    Tensors are indexed on their first axis, dicts of tensors (observations) per key; a
    tensor whose first axis is ``k * n`` (the per-head credit of departures 5 and 6, packed
    ``k`` entries per sample and flattened) keeps the ``k`` entries of each kept row.
    """
    n = keep.shape[0]

    def pick(x: Any) -> Any:
        if isinstance(x, dict):
            return {key: pick(v) for key, v in x.items()}
        if not isinstance(x, th.Tensor):
            return x
        if x.shape[0] == n:
            return x[keep]
        return x.view(n, -1)[keep].flatten()

    return type(samples)(*(pick(field) for field in samples))


class MAPPO(MaskablePPO):
    """Multi-agent PPO with centralized training and decentralized execution.

    Parameters are those of :class:`sb3_contrib.MaskablePPO`. ``policy="MultiInputPolicy"``
    is :class:`~policies.actor_critic.MAPPOPolicy` (the observations are a Dict, so SB3
    refuses ``"MlpPolicy"``). On a swarm VecEnv (one sub-environment per UAV,
    ``SwarmVecEnv``) the centralized critic's layout defaults to the env's
    (:func:`~policies.extractors.swarm_dims`), so ``MAPPO("MultiInputPolicy", env)`` works;
    ``policy_kwargs=dict(critic_extractor_kwargs=dict(num_agents=U, num_bs=B))`` overrides it.

    On any PettingZoo ``ParallelEnv`` through :class:`~policies.wrappers.ParallelEnvVec`,
    the critic's layout is the wrapper's ``critic_dims``, and the samples of agents that
    left the episode or have not joined it are left out of the update (departure 7).

    :param myopic_heads: per-head credit (departure 5; ``train.myopic_heads``).
    :param team_heads: per-head team credit (departure 6; ``train.team_heads``).
    :param ent_coef_final: the entropy weight at the end of training, annealed linearly from
        ``ent_coef`` with the progress (as SB3's learning-rate schedules); None keeps
        ``ent_coef`` (``train.ent_coef_final``; not in the paper, MODEL.md).
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"MultiInputPolicy": MAPPOPolicy}
    policy: MAPPOPolicy

    def __init__(
        self,
        policy: str | type[MAPPOPolicy],
        env: GymEnv | str,
        *args: Any,
        myopic_heads: bool = False,
        team_heads: bool = False,
        ent_coef_final: float | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        **kwargs: Any,
    ) -> None:
        if ent_coef_final is not None and not ent_coef_final >= 0:
            raise ValueError(f"ent_coef_final: must be >= 0, got {ent_coef_final}")
        self.ent_coef_final = ent_coef_final
        if myopic_heads and team_heads:
            raise ValueError("myopic_heads and team_heads: one credit per head, choose one")
        self.myopic_heads = myopic_heads
        self.team_heads = team_heads
        policy_kwargs = dict(policy_kwargs or {})
        policy_class = (
            self.policy_aliases.get(policy, policy) if isinstance(policy, str) else policy
        )
        critic_class = policy_kwargs.get("critic_extractor_class", CentralCriticExtractor)
        if (
            isinstance(policy_class, type)
            and issubclass(policy_class, MAPPOPolicy)
            and isinstance(critic_class, type)
            and issubclass(critic_class, CentralCriticExtractor)
        ):
            # MAPPO: the centralized critic reads the env's layout unless told otherwise.
            policy_kwargs["critic_extractor_kwargs"] = with_swarm_dims(
                policy_kwargs.get("critic_extractor_kwargs"), env
            )
        # policy_kwargs through kwargs: MaskablePPO's parameter is positional too, which mypy
        # cannot rule out for *args.
        kwargs["policy_kwargs"] = policy_kwargs
        super().__init__(policy, env, *args, **kwargs)

    def _pack_head_credit(self) -> int:
        """Per-head credit (departures 5 and 6): replace the buffer's ``advantages``
        (n_steps, n_envs) by (n_steps, n_envs, 2 + H) ``[GAE advantage, the link and MA heads'
        credit, H old per-head log-probabilities]``, which the buffer's minibatches then carry
        flattened; returns H.

        The link and MA heads' credit is the TD residual (``myopic_heads``), which inverts
        GAE's recursion ``A_t = delta_t + gamma lambda (1 - d_{t+1}) A_{t+1}`` (the last
        step's advantage is its residual), or the team's advantage (``team_heads``,
        :func:`team_advantages`). The old per-head log-probabilities are those of the
        parameters that collected the rollout: no update has happened since.
        """
        buf = self.rollout_buffer
        adv = buf.advantages
        if self.team_heads:
            delta = team_advantages(adv)
        else:
            delta = td_residuals(adv, buf.episode_starts, self.gamma, self.gae_lambda)
        n_steps, n_envs = adv.shape
        heads = len(self.action_space.nvec)  # type: ignore[attr-defined]
        assert isinstance(buf.observations, dict)  # a Dict observation space's buffer
        obs = {
            k: th.as_tensor(v.reshape(n_steps * n_envs, *v.shape[2:]), device=self.device)
            for k, v in buf.observations.items()
        }
        actions = th.as_tensor(buf.actions.reshape(n_steps * n_envs, -1), device=self.device)
        masks = th.as_tensor(buf.action_masks.reshape(n_steps * n_envs, -1), device=self.device)
        with th.no_grad():
            _, old, _ = self.policy.evaluate_actions_per_head(obs, actions, action_masks=masks)
        old_np = old.cpu().numpy().reshape(n_steps, n_envs, heads)
        buf.advantages = np.concatenate([adv[..., None], delta[..., None], old_np], axis=-1).astype(
            np.float32
        )
        return heads

    def current_ent_coef(self) -> float:
        """The entropy weight of the next update: ``ent_coef``, or with ``ent_coef_final``
        linear in the progress (``ent_coef`` at the start, ``ent_coef_final`` at the end)."""
        start = float(self.ent_coef)
        if self.ent_coef_final is None:
            return start
        remaining = self._current_progress_remaining
        return self.ent_coef_final + remaining * (start - self.ent_coef_final)

    def train(self) -> None:
        """Update policy using the currently gathered rollout buffer.

        SB3's ``PPO.train`` copied, because no smaller hook reaches the loss, with every
        departure marked ``MAPPO (n)``; it stays one function so that it reads side by side
        with its parent (STYLE.md: copy only when no hook serves, and mark each change).
        """
        self.policy.set_training_mode(True)
        # MAPPO (7): the samples of inactive sub-environments, found before the buffer's
        # first get() flattens its arrays to (n_envs * n_steps, ...).
        active = active_samples(self.rollout_buffer.action_masks)
        if active is not None and not active.any():
            return  # no agent acted in this rollout: nothing to learn from
        if active is not None and self.team_heads:
            raise ValueError(
                "team_heads averages the advantages of every sub-environment, and this rollout "
                "has inactive ones (agents that left or had not joined): use team_heads=False"
            )
        heads = self._pack_head_credit() if self.myopic_heads or self.team_heads else 0
        self._update_learning_rate(self.policy.optimizer)
        clip_range = self.clip_range(self._current_progress_remaining)  # type: ignore[operator]
        ent_coef = self.current_ent_coef()
        clip_range_vf = None
        if self.clip_range_vf is not None:
            clip_range_vf = self.clip_range_vf(self._current_progress_remaining)  # type: ignore[operator]

        # MAPPO (2): value targets in normalized units; statistics updated once per rollout.
        normalizer = getattr(self.policy, "value_normalizer", None)
        if normalizer is not None:
            returns = self.rollout_buffer.returns
            if active is not None:
                returns = returns[active]  # MAPPO (7): active samples only
            normalizer.update(th.as_tensor(returns, device=self.device))
            stats = normalizer.stats()  # fixed for this update: computed once

        def norm(x: th.Tensor) -> th.Tensor:
            return normalizer.normalize(x, stats) if normalizer is not None else x

        entropy_losses, pg_losses, value_losses, clip_fractions = [], [], [], []
        approx_kl_divs: list[float] = []
        continue_training = True
        loss = th.zeros(())
        for epoch in range(self.n_epochs):
            approx_kl_divs = []
            for rollout_data in self.rollout_buffer.get(self.batch_size):
                if active is not None:
                    # MAPPO (7): inactive samples never reach the loss.
                    keep = rollout_data.action_masks.any(dim=1)
                    if not bool(keep.any()):
                        continue  # no step of the optimizer on a minibatch without a sample
                    rollout_data = select_samples(rollout_data, keep)
                actions = rollout_data.actions
                if isinstance(self.action_space, spaces.Discrete):
                    actions = rollout_data.actions.long().flatten()
                if heads:
                    # MAPPO (5, 6): per-head credit and one clipped surrogate per head.
                    values, head_lp, entropy = self.policy.evaluate_actions_per_head(
                        rollout_data.observations,
                        actions,
                        action_masks=rollout_data.action_masks,
                    )
                    packed = rollout_data.advantages.view(-1, 2 + heads)
                    credit = packed[:, :2]
                    if self.normalize_advantage and len(credit) > 1:
                        credit = (credit - credit.mean(0)) / (credit.std(0) + 1e-8)
                    per_head = th.cat(
                        [credit[:, :1], credit[:, 1:2].expand(-1, heads - 1)], dim=1
                    )  # heading: own GAE; link and MA heads: TD residual or team GAE
                    log_prob = head_lp.sum(dim=1)
                    ratio = th.exp(head_lp - packed[:, 2:])
                    surrogate = th.min(
                        per_head * ratio,
                        per_head * th.clamp(ratio, 1 - clip_range, 1 + clip_range),
                    )
                    policy_loss = -surrogate.sum(dim=1).mean()
                    old_log_prob = packed[:, 2:].sum(dim=1)
                else:
                    values, log_prob, entropy = self.policy.evaluate_actions(
                        rollout_data.observations, actions, action_masks=rollout_data.action_masks
                    )
                    advantages = rollout_data.advantages
                    # MAPPO (4): normalization does not make sense if the batch has one sample.
                    if self.normalize_advantage and len(advantages) > 1:
                        advantages = (advantages - advantages.mean()) / (advantages.std() + 1e-8)

                    ratio = th.exp(log_prob - rollout_data.old_log_prob)
                    policy_loss_1 = advantages * ratio
                    policy_loss_2 = advantages * th.clamp(ratio, 1 - clip_range, 1 + clip_range)
                    policy_loss = -th.min(policy_loss_1, policy_loss_2).mean()
                    old_log_prob = rollout_data.old_log_prob
                values = values.flatten()
                pg_losses.append(policy_loss.item())
                clip_fractions.append(th.mean((th.abs(ratio - 1) > clip_range).float()).item())

                # MAPPO (1) + (2): eq. vf, max of unclipped and clipped squared errors.
                value_loss = clipped_value_loss(
                    norm(values),
                    norm(rollout_data.old_values),
                    norm(rollout_data.returns),
                    clip_range_vf,
                )
                value_losses.append(value_loss.item())

                entropy_loss = -th.mean(-log_prob) if entropy is None else -th.mean(entropy)
                entropy_losses.append(entropy_loss.item())
                loss = policy_loss + ent_coef * entropy_loss + self.vf_coef * value_loss

                with th.no_grad():
                    log_ratio = log_prob - old_log_prob
                    approx_kl_divs.append(float(th.mean((th.exp(log_ratio) - 1) - log_ratio)))

                self.policy.optimizer.zero_grad()
                loss.backward()
                th.nn.utils.clip_grad_norm_(self.policy.parameters(), self.max_grad_norm)
                self.policy.optimizer.step()

            self._n_updates += 1
            # MAPPO (3): stop after an epoch whose mean KL exceeds kappa (Algorithm 1).
            if self.target_kl is not None and np.mean(approx_kl_divs) > self.target_kl:
                continue_training = False
                if self.verbose >= 1:
                    print(f"Early stopping after epoch {epoch}: KL {np.mean(approx_kl_divs):.4f}")
            if not continue_training:
                break

        values_flat = self.rollout_buffer.values.flatten()
        returns_flat = self.rollout_buffer.returns.flatten()
        if active is not None:
            # MAPPO (7): the buffer is flattened as swap_and_flatten does, env-major.
            flat_active = active.swapaxes(0, 1).reshape(-1)
            values_flat, returns_flat = values_flat[flat_active], returns_flat[flat_active]
        explained_var = explained_variance(values_flat, returns_flat)
        self.logger.record("train/entropy_loss", np.mean(entropy_losses))
        if self.ent_coef_final is not None:
            self.logger.record("train/ent_coef", ent_coef)
        self.logger.record("train/policy_gradient_loss", np.mean(pg_losses))
        self.logger.record("train/value_loss", np.mean(value_losses))
        self.logger.record("train/approx_kl", np.mean(approx_kl_divs))
        self.logger.record("train/clip_fraction", np.mean(clip_fractions))
        self.logger.record("train/loss", loss.item())
        self.logger.record("train/explained_variance", explained_var)
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/clip_range", clip_range)
        self.logger.record("train/epochs", epoch + 1)
        if clip_range_vf is not None:
            self.logger.record("train/clip_range_vf", clip_range_vf)
        if normalizer is not None:
            mean, std = normalizer.stats()
            self.logger.record("train/value_norm_mean", float(mean))
            self.logger.record("train/value_norm_std", float(std))


class IPPO(MAPPO):
    """Independent PPO: MAPPO with a decentralized critic on the local observation."""

    def __init__(
        self, *args: Any, policy_kwargs: dict[str, Any] | None = None, **kwargs: Any
    ) -> None:
        policy_kwargs = dict(policy_kwargs or {})
        policy_kwargs.setdefault("critic_extractor_class", LocalExtractor)
        policy_kwargs.setdefault("critic_extractor_kwargs", {})
        super().__init__(*args, policy_kwargs=policy_kwargs, **kwargs)
