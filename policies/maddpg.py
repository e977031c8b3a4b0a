"""MADDPG-CSI (Sec. V-B; Lowe et al. 2017) on Stable-Baselines3's ``OffPolicyAlgorithm``.

Decentralized actors with parameter sharing (:class:`~policies.maddpg_policy.SharedActor` on
``obs["local"]``), a centralized agent-specific critic ``Q_i(s, a_1..a_U)``
(:class:`~policies.maddpg_policy.CentralQCritic`), a replay buffer of whole swarm slots
(:class:`~policies.buffers.SwarmReplayBuffer`), target networks with soft (Polyak) updates.
Discrete heads: the actor update differentiates through a straight-through Gumbel-softmax
sample of each masked head; the target actor takes the masked mode; exploration samples the
masked categorical (after a warm-up of uniformly random masked actions).

One gradient step on ``B`` swarm rows (``U`` agents each, ``A`` one-hot width):

* critic: ``y_i = r_i + gamma (1 - d) Q'_i(s', mode(mu'(o'_1)), ..., mode(mu'(o'_U)))``,
  loss ``mean_{b,i} (Q_i(s, a) - y_i)^2`` with the buffer's joint action ``a``;
* actor: ``-mean_{b,i} Q_i(s, a_1, .., gs(mu(o_i)), .., a_U) + c mean(logits^2)``, agent
  ``i``'s action replaced by its straight-through Gumbel-softmax sample ``gs``, the others
  from the buffer;
* targets: ``theta' <- tau theta + (1 - tau) theta'`` for actor and critic.

The hooks overridden (``OffPolicyAlgorithm`` has no action masks), each marked ``# MADDPG:``:
``_setup_model`` (buffer, aliases, critic learning rate), ``_setup_learn`` and
``_store_transition`` (the masks of the current and next observation travel with every
transition), ``_sample_action`` (masked warm-up and exploration), ``predict`` (masks, with
MaskablePPO's signature), ``train``, ``learn`` (``log_interval`` in missions).
"""

from __future__ import annotations

import io
import pathlib
from typing import Any, ClassVar, TypeVar

import numpy as np
import torch as th
import torch.nn.functional as F
from gymnasium import spaces
from sb3_contrib.common.maskable.utils import get_action_masks
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.noise import ActionNoise
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule
from stable_baselines3.common.utils import FloatSchedule, polyak_update, update_learning_rate

from policies.buffers import SwarmReplayBuffer, SwarmReplayBufferSamples
from policies.extractors import with_swarm_dims
from policies.maddpg_policy import (
    CentralQCritic,
    MADDPGPolicy,
    SharedActor,
    gumbel_softmax_heads,
    heads_entropy,
    mask_logits,
    masked_argmax,
    one_hot_actions,
)
from sagin.env.actions import random_masked_actions

__all__ = ["MADDPG"]

SelfMADDPG = TypeVar("SelfMADDPG", bound="MADDPG")


class MADDPG(OffPolicyAlgorithm):
    """Multi-agent DDPG with a shared masked Gumbel-softmax actor and centralized critics.

    The VecEnv's sub-environments are the agents of one swarm (``SwarmVecEnv``), stepped
    together; its ``action_masks`` (sb3-contrib's flattened layout) are always applied.
    Counting follows SB3: a timestep is one agent-step (a slot of the swarm is ``U``).

    :param policy: ``"MultiInputPolicy"`` (:class:`~policies.maddpg_policy.MADDPGPolicy`; the
        observations are a Dict, so SB3 refuses ``"MlpPolicy"``). Its critic's layout
        ``num_agents=U, num_bs=B`` defaults to the env's (:func:`~policies.extractors.swarm_dims`);
        ``policy_kwargs`` given explicitly win.
    :param env: the swarm as a VecEnv, one sub-environment per agent.
    :param learning_rate: the actor's Adam learning rate (or schedule).
    :param critic_learning_rate: the critic's Adam learning rate (or schedule).
    :param buffer_size: replay capacity in agent transitions (``buffer_size // U`` slots).
    :param learning_starts: agent-steps of uniformly random masked actions before learning.
    :param batch_size: swarm slots per gradient step (each gives the critic ``U`` samples).
    :param tau: soft update coefficient of the target networks.
    :param gamma: discount factor.
    :param train_freq: slots (VecEnv steps) between updates.
    :param gradient_steps: gradient steps per update.
    :param gumbel_temperature: temperature of the Gumbel-softmax relaxation (actor update).
    :param max_grad_norm: gradient clipping of actor and critic (max L2 norm).
    :param logit_reg: weight of ``mean(logits^2)`` in the actor loss (Lowe et al.'s reference
        code uses 1e-3), against saturating heads.
    :param replay_buffer_class: default :class:`~policies.buffers.SwarmReplayBuffer`.
    :param replay_buffer_kwargs: its keyword arguments.
    :param stats_window_size: episodes averaged in the ``rollout/`` logs.
    :param tensorboard_log: TensorBoard folder (None: no logging).
    :param policy_kwargs: keyword arguments of the policy.
    :param verbose: 0 silent, 1 info, 2 debug.
    :param seed: seed of the networks, the warm-up actions and the buffer sampling.
    :param device: torch device.
    :param _init_setup_model: build the networks now (False when loading).
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"MultiInputPolicy": MADDPGPolicy}
    policy: MADDPGPolicy
    actor: SharedActor
    actor_target: SharedActor
    critic: CentralQCritic
    critic_target: CentralQCritic
    replay_buffer: SwarmReplayBuffer

    def __init__(
        self,
        policy: str | type[MADDPGPolicy],
        env: GymEnv | str,
        learning_rate: float | Schedule = 1e-4,
        critic_learning_rate: float | Schedule = 1e-3,
        buffer_size: int = 1_000_000,
        learning_starts: int = 1000,
        batch_size: int = 256,
        tau: float = 0.01,
        gamma: float = 0.99,
        train_freq: int = 1,
        gradient_steps: int = 1,
        gumbel_temperature: float = 1.0,
        max_grad_norm: float = 0.5,
        logit_reg: float = 1e-3,
        replay_buffer_class: type[ReplayBuffer] | None = None,
        replay_buffer_kwargs: dict[str, Any] | None = None,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        _init_setup_model: bool = True,
    ) -> None:
        policy_class = (
            self.policy_aliases.get(policy, policy) if isinstance(policy, str) else policy
        )
        if isinstance(policy_class, type) and issubclass(policy_class, MADDPGPolicy):
            # MADDPG: the centralized critics read the env's layout unless told otherwise.
            policy_kwargs = with_swarm_dims(policy_kwargs, env)
        super().__init__(
            policy,
            env,
            learning_rate,
            buffer_size,
            learning_starts,
            batch_size,
            tau,
            gamma,
            train_freq,
            gradient_steps,
            action_noise=None,
            replay_buffer_class=replay_buffer_class or SwarmReplayBuffer,
            replay_buffer_kwargs=replay_buffer_kwargs,
            policy_kwargs=policy_kwargs,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            verbose=verbose,
            device=device,
            seed=seed,
            sde_support=False,
            supported_action_spaces=(spaces.MultiDiscrete,),
            support_multi_env=True,
        )
        self.critic_learning_rate = critic_learning_rate
        self.gumbel_temperature = gumbel_temperature
        self.max_grad_norm = max_grad_norm
        self.logit_reg = logit_reg
        self._last_masks: np.ndarray | None = None
        if _init_setup_model:
            self._setup_model()

    # ------------------------------------------------------------------ setup

    def _setup_model(self) -> None:
        super()._setup_model()
        # MADDPG: aliases as TD3, a second learning-rate schedule for the critic.
        self.actor, self.actor_target = self.policy.actor, self.policy.actor_target
        self.critic, self.critic_target = self.policy.critic, self.policy.critic_target
        if self.critic.num_agents != self.n_envs:
            raise ValueError(
                f"the critic is built for {self.critic.num_agents} agents, the env has "
                f"{self.n_envs} (policy_kwargs num_agents)"
            )
        self.critic_lr_schedule = FloatSchedule(self.critic_learning_rate)
        update_learning_rate(self.critic.optimizer, self.critic_lr_schedule(1.0))
        self._nvec = [int(n) for n in self.action_space.nvec]  # type: ignore[attr-defined]
        self._warmup_rng = np.random.default_rng(self.seed)

    def _setup_learn(
        self,
        total_timesteps: int,
        callback: MaybeCallback = None,
        reset_num_timesteps: bool = True,
        tb_log_name: str = "run",
        progress_bar: bool = False,
    ) -> tuple[int, BaseCallback]:
        out = super()._setup_learn(
            total_timesteps, callback, reset_num_timesteps, tb_log_name, progress_bar
        )
        # MADDPG: the masks of the observation the next action is taken from.
        assert self.env is not None  # SB3's _setup_learn has reset it
        self._last_masks = get_action_masks(self.env)
        return out

    def save_replay_buffer(self, path: str | pathlib.Path | io.BufferedIOBase) -> None:
        """The replay buffer as ``.npz`` (:meth:`SwarmReplayBuffer.save_npz`), not SB3's
        pickle: loading it runs no code."""
        if not isinstance(self.replay_buffer, SwarmReplayBuffer):
            super().save_replay_buffer(path)
            return
        self.replay_buffer.save_npz(path)  # type: ignore[arg-type]

    def load_replay_buffer(
        self, path: str | pathlib.Path | io.BufferedIOBase, truncate_last_traj: bool = True
    ) -> None:
        """Fill the replay buffer from :meth:`save_replay_buffer`'s ``.npz``."""
        del truncate_last_traj  # whole missions are stored; nothing to truncate
        if not isinstance(self.replay_buffer, SwarmReplayBuffer):
            raise TypeError("MADDPG.load_replay_buffer reads a SwarmReplayBuffer's .npz only")
        self.replay_buffer.load_npz(path)  # type: ignore[arg-type]

    def _excluded_save_params(self) -> list[str]:
        return [
            *super()._excluded_save_params(),
            "actor",
            "critic",
            "actor_target",
            "critic_target",
            "critic_lr_schedule",
            "_last_masks",
            "_warmup_rng",
        ]

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        return ["policy", "actor.optimizer", "critic.optimizer"], []

    # ------------------------------------------------------------------ acting

    def predict(
        self,
        observation: np.ndarray | dict[str, np.ndarray],
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
        action_masks: np.ndarray | None = None,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        """Actions for ``observation`` (as MaskablePPO's ``predict``).

        :param action_masks: flattened masks, ``(n, sum(nvec))`` bool; None allows all.
        :param deterministic: the masked mode of every head, else a sample.
        """
        return self.policy.predict(observation, state, episode_start, deterministic, action_masks)

    def _sample_action(
        self,
        learning_starts: int,
        action_noise: ActionNoise | None = None,
        n_envs: int = 1,
    ) -> tuple[np.ndarray, np.ndarray]:
        # MADDPG: the warm-up is uniform over the *allowed* values (SB3 samples the whole
        # action space), exploration samples the masked categorical of the actor.
        del action_noise, n_envs
        assert self._last_masks is not None, "_setup_learn() sets the masks"
        if self.num_timesteps < learning_starts:
            actions = random_masked_actions(
                self._last_masks, np.asarray(self._nvec), self._warmup_rng
            )
        else:
            assert self._last_obs is not None, "self._last_obs was not set"
            actions, _ = self.predict(
                self._last_obs,
                deterministic=False,
                action_masks=self._last_masks,
            )
        return actions, actions

    def _store_transition(
        self,
        replay_buffer: ReplayBuffer,
        buffer_action: np.ndarray,
        new_obs: np.ndarray | dict[str, np.ndarray],
        reward: np.ndarray,
        dones: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        # MADDPG: the masks of this slot and of the next observation go with the transition.
        # After a mission's last slot the VecEnv has reset; the next observation is then the
        # terminal one, whose masks are the last slot's (as SwarmEnv reports them).
        assert self._last_masks is not None and self.env is not None
        new_masks = get_action_masks(self.env)
        next_masks = np.where(np.asarray(dones)[:, None], self._last_masks, new_masks)
        assert isinstance(replay_buffer, SwarmReplayBuffer)
        replay_buffer.stage_action_masks(self._last_masks, next_masks)
        super()._store_transition(replay_buffer, buffer_action, new_obs, reward, dones, infos)
        self._last_masks = new_masks

    # ------------------------------------------------------------------ learning

    def train(self, gradient_steps: int, batch_size: int = 256) -> None:
        """``gradient_steps`` MADDPG updates of critic, actor and targets on sampled slots."""
        self.policy.set_training_mode(True)
        self._update_learning_rate(self.actor.optimizer)
        critic_lr = self.critic_lr_schedule(self._current_progress_remaining)
        update_learning_rate(self.critic.optimizer, critic_lr)
        nvec = self._nvec
        for _ in range(gradient_steps):
            self._n_updates += 1
            data: SwarmReplayBufferSamples = self.replay_buffer.sample(
                batch_size, env=self._vec_normalize_env
            )
            actions = one_hot_actions(data.actions, nvec)  # (B, U, A)

            with th.no_grad():
                next_logits = mask_logits(
                    self.actor_target(data.next_observations), data.next_action_masks
                )
                next_actions = one_hot_actions(masked_argmax(next_logits, nvec), nvec)
                next_q = self.critic_target(data.next_observations, next_actions)  # (B, U)
                target_q = data.rewards + (1.0 - data.dones) * self.gamma * next_q

            q = self.critic(data.observations, actions)
            critic_loss = F.mse_loss(q, target_q)
            self.critic.optimizer.zero_grad()
            critic_loss.backward()
            critic_norm = th.nn.utils.clip_grad_norm_(self.critic.parameters(), self.max_grad_norm)
            self.critic.optimizer.step()

            raw_logits = self.actor(data.observations)
            logits = mask_logits(raw_logits, data.action_masks)
            own = gumbel_softmax_heads(logits, nvec, self.gumbel_temperature)
            # Only the actor is stepped here: no gradients into the critic's weights.
            self.critic.requires_grad_(False)
            q_own = self.critic.q_own_action(data.observations, actions, own)
            self.critic.requires_grad_(True)
            actor_loss = -q_own.mean() + self.logit_reg * (raw_logits**2).mean()
            self.actor.optimizer.zero_grad()
            actor_loss.backward()
            th.nn.utils.clip_grad_norm_(self.actor.parameters(), self.max_grad_norm)
            self.actor.optimizer.step()

            polyak_update(self.critic.parameters(), self.critic_target.parameters(), self.tau)
            polyak_update(self.actor.parameters(), self.actor_target.parameters(), self.tau)

            # Means over the gradient steps up to the next dump (once per mission).
            log = self.logger.record_mean
            log("train/critic_loss", critic_loss.item())
            log("train/actor_loss", actor_loss.item())
            log("train/q_mean", q.mean().item())
            log("train/critic_grad_norm", float(critic_norm))
            log("train/entropy", heads_entropy(logits.detach(), nvec).mean().item())
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/critic_learning_rate", critic_lr)

    def learn(
        self: SelfMADDPG,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 1,
        tb_log_name: str = "MADDPG",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfMADDPG:
        """As SB3's ``learn``; ``total_timesteps`` in agent-steps.

        :param log_interval: missions between log dumps. A mission ends the episodes of all
            ``U`` sub-environments at once, so SB3's episode count advances by ``U``.
        """
        return super().learn(
            total_timesteps,
            callback,
            log_interval * self.n_envs,
            tb_log_name,
            reset_num_timesteps,
            progress_bar,
        )
