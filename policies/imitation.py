"""Warm start by imitation: behaviour cloning of a teacher policy into a MAPPO model.

The warm-started arm ``mappo-rbhr-ckm-bc`` clones the CKM-only look-ahead greedy
(:class:`sagin.baselines.greedy.GreedyPolicy`) into the shared actor before PPO fine-tuning.
The teacher reads the map and the ephemerides only, so the arm keeps the zero-online-CSI
property of MAPPO-RBHR-CKM. It is reported apart from the from-scratch result.

Two losses, one pass over the teacher's missions per epoch:

- the actor: masked cross-entropy ``-log pi(a_teacher | o, mask)`` (the same masked
  distribution PPO samples from, so a masked-out teacher action is impossible);
- the critic: the squared error to the teacher's discounted per-agent returns (in normalized
  units where the model normalizes values), so that PPO's first advantages are not the noise of
  an untrained critic, which would pull the cloned actor away at once.

A separate Adam optimizer is used, so PPO's optimizer state starts fresh.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import numpy as np
import torch as th
from numpy.typing import NDArray

from sagin.env.swarm import SwarmEnv

__all__ = ["BCStats", "Demonstrations", "behaviour_clone", "collect_demonstrations"]

Policy = Callable[[dict[str, NDArray[np.float32]], NDArray[np.bool_]], NDArray[np.int64]]


class Demonstrations(NamedTuple):
    """A teacher's missions, flattened over (slot, agent): ``n = missions * N * U`` rows (in a
    changing swarm only the UAV-slots in the air)."""

    local: NDArray[np.float32]
    """(n, D_local) local observations."""
    global_: NDArray[np.float32]
    """(n, D_global) global states."""
    masks: NDArray[np.bool_]
    """(n, sum(nvec)) action masks."""
    actions: NDArray[np.int64]
    """(n, len(nvec)) the teacher's actions."""
    returns: NDArray[np.float32]
    """(n,) discounted per-agent returns of the environment's reward from that slot on."""
    see_bpj: NDArray[np.float64]
    """(missions,) swarm SEE of each mission, on the environment's metric channel."""


class BCStats(NamedTuple):
    """What behaviour cloning reached."""

    actor_loss: float
    """Final epoch's mean masked cross-entropy [nat]."""
    value_loss: float
    """Final epoch's mean squared value error (normalized units where normalized)."""
    accuracy: float
    """Share of rows whose deterministic action equals the teacher's, on all heads."""
    samples: int


def collect_demonstrations(
    env: SwarmEnv, teacher: Policy, seeds: Sequence[int], gamma: float
) -> Demonstrations:
    """Fly one mission per seed with ``teacher`` and record what the actor and critic see."""
    local, glob, masks, actions, rewards, see = [], [], [], [], [], []
    for seed in seeds:
        obs, _ = env.reset(seed=int(seed))
        ep_r = []
        while True:
            m = env.action_masks()
            a = teacher(obs, m)
            local.append(obs["local"])
            glob.append(obs["global"])
            masks.append(m)
            actions.append(a)
            obs, r, _, truncated, info = env.step(a)
            ep_r.append(r)
            if truncated:
                break
        # Discounted returns of the finished mission, (N, U); the mission is cut by the time
        # limit after its last slot, where nothing follows.
        r_arr = np.asarray(ep_r)
        g = np.zeros_like(r_arr)
        acc = np.zeros(r_arr.shape[1])
        for n in range(len(r_arr) - 1, -1, -1):
            acc = r_arr[n] + gamma * acc
            g[n] = acc
        rewards.append(g)
        see.append(info["episode"]["see_swarm_bpj"])
    all_masks = np.concatenate(masks)
    acting = all_masks.any(axis=1)  # a UAV on the ground (a changing swarm) teaches nothing
    return Demonstrations(
        np.concatenate(local).astype(np.float32)[acting],
        np.concatenate(glob).astype(np.float32)[acting],
        all_masks[acting],
        np.concatenate(actions).astype(np.int64)[acting],
        np.concatenate(rewards).reshape(-1).astype(np.float32)[acting],
        np.asarray(see),
    )


def behaviour_clone(
    model: Any,
    demos: Demonstrations,
    epochs: int = 20,
    batch_size: int = 256,
    learning_rate: float = 1e-3,
    seed: int = 0,
) -> BCStats:
    """Fit ``model.policy`` (a MAPPO/IPPO policy) to ``demos``; returns the final statistics.

    :param epochs: passes over the demonstrations.
    :param batch_size: rows per gradient step.
    :param learning_rate: Adam learning rate (a separate optimizer from PPO's).
    :param seed: seed of the mini-batch order.
    """
    policy = model.policy
    device = policy.device
    policy.set_training_mode(True)
    obs = {
        "local": th.as_tensor(demos.local, device=device),
        "global": th.as_tensor(demos.global_, device=device),
    }
    masks = th.as_tensor(demos.masks, device=device)
    actions = th.as_tensor(demos.actions, device=device)
    returns = th.as_tensor(demos.returns, device=device)
    normalizer = getattr(policy, "value_normalizer", None)
    if normalizer is not None:
        normalizer.update(returns)
        stats = normalizer.stats()
        targets = normalizer.normalize(returns, stats)
    else:
        targets = returns
    opt = th.optim.Adam(policy.parameters(), lr=learning_rate)
    gen = th.Generator().manual_seed(seed)
    n = len(actions)
    actor_losses: list[float] = []
    value_losses: list[float] = []
    for _ in range(epochs):
        actor_losses, value_losses = [], []
        for idx in th.randperm(n, generator=gen).split(batch_size):
            mb_obs = {k: v[idx] for k, v in obs.items()}
            values, log_prob, _ = policy.evaluate_actions(
                mb_obs, actions[idx], action_masks=masks[idx]
            )
            v = values.flatten()
            if normalizer is not None:
                v = normalizer.normalize(v, stats)
            actor_loss = -log_prob.mean()
            value_loss = ((v - targets[idx]) ** 2).mean()
            opt.zero_grad()
            (actor_loss + value_loss).backward()
            th.nn.utils.clip_grad_norm_(policy.parameters(), model.max_grad_norm)
            opt.step()
            actor_losses.append(actor_loss.item())
            value_losses.append(value_loss.item())
    policy.set_training_mode(False)
    with th.no_grad():
        correct = 0
        for idx in th.arange(n).split(4096):
            dist = policy.get_distribution({k: v[idx] for k, v in obs.items()}, masks[idx])
            mode = dist.get_actions(deterministic=True)
            correct += int((mode == actions[idx]).all(dim=1).sum())
    return BCStats(float(np.mean(actor_losses)), float(np.mean(value_losses)), correct / n, n)
