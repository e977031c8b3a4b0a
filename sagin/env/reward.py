"""The swarm's reward: named reward functions of one slot's outcome (eq. reward_sec, Sec. IV-B).

A reward function maps a :class:`SlotOutcome` (what the reward's CSI source says about the
slot just executed) and the environment's :class:`~sagin.env.options.EnvOptions` to one
reward per UAV. The environment looks its function up by the ``credit`` option
(``train.credit``) in :data:`sagin.config.REWARDS`, the one table of reward names (the
configuration checks a name against it when it is loaded), so a new reward is a new
registered function (:func:`register_reward`), never an edit of
:meth:`sagin.env.swarm.SwarmEnv.step`:

============== ============================================================================
name           reward of UAV ``u``
============== ============================================================================
``hybrid``     ``beta r_u + (1 - beta) mean_v r_v`` with ``r_u = SEE_u / SEE_ref`` (the
               paper's individual term, :func:`individual_see`; eq. reward_sec and the
               hybrid reward); ``beta = 1`` is the individual reward (RB ablation),
               ``beta = 0`` the team reward
``difference`` the same mix of the difference reward ``r_u - x_u / SEE_ref``, ``x_u`` the SEE
               that ``u``'s power share costs the UAVs served with it
               (:func:`power_share_externality`; not in the paper, MODEL.md)
============== ============================================================================

``SEE_ref = B / P(v)`` is the SEE of 1 bit/s/Hz at cruise power, so a reward is a
power-weighted spectral efficiency of O(1-20). Per-head credit (the link and MA heads learning
from another advantage than the heading head) is the learner's, not the reward's:
:mod:`policies.mappo`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple, cast

import numpy as np
from numpy.typing import NDArray

from sagin.config import REWARDS, ConfigError
from sagin.env.options import EnvOptions

__all__ = [
    "RewardFn",
    "SlotOutcome",
    "check_rewards",
    "difference_reward",
    "get_reward",
    "hybrid",
    "hybrid_reward",
    "individual_see",
    "power_share_externality",
    "register_reward",
]


class SlotOutcome(NamedTuple):
    """What a reward function may read about one executed slot, from the reward's CSI source."""

    rate_bps_hz: NDArray[np.float64]
    """(U,) ergodic secrecy rate of each UAV in the slot [bit/s/Hz]."""
    power_w: NDArray[np.float64]
    """(U,) propulsion power of each UAV in the slot [W]."""
    links: NDArray[np.int64]
    """(U,) serving BS, -1 for unserved."""
    config_gains: NDArray[np.float64]
    """(U, B) channel gain of each UAV's executed MA configuration on every BS (linear)."""
    snr_scale: NDArray[np.float64]
    """(B,) ``P_b / sigma^2``: a gain times this is the single-user receive SNR (linear)."""
    bandwidth_hz: float
    """The UAV's bandwidth ``B`` [Hz]."""
    see_ref_bpj: float
    """``SEE_ref = B / P(v)``, the SEE of 1 bit/s/Hz at cruise power [bit/J]."""


RewardFn = Callable[[SlotOutcome, EnvOptions], NDArray[np.float64]]
"""A reward function: ``fn(outcome, options) -> (U,) rewards``."""


def individual_see(o: SlotOutcome) -> NDArray[np.float64]:
    """(U,) the paper's individual term ``r_u = SEE_u / SEE_ref`` (eq. reward_sec)."""
    return o.bandwidth_hz * o.rate_bps_hz / o.power_w / o.see_ref_bpj


def hybrid(individual: NDArray[np.float64], beta: float) -> NDArray[np.float64]:
    """(U,) the hybrid reward ``beta r_u + (1 - beta) mean_v r_v`` of individual terms (U,)."""
    return beta * individual + (1.0 - beta) * individual.mean()


def power_share_externality(
    snr: NDArray[np.float64],
    links: NDArray[np.int64],
    num_bs: int,
    weights: NDArray[np.float64] | None = None,
) -> NDArray[np.float64]:
    """(U,) rate the UAVs served with each UAV would gain without it [bit/s/Hz].

    A BS splits its power equally over its ``n`` served UAVs (:func:`sagin.phy.link.serve_users`);
    with one UAV fewer each of the others gets ``P_b / (n - 1)``. In the single-user model of
    that split (interference suppressed by the RZF precoder) UAV ``v`` gains
    ``d_v = log2(1 + s_v / (n - 1)) - log2(1 + s_v / n)``, ``s_v`` its single-user SNR; the
    externality of ``u`` is the sum of ``d_v`` over the others on its BS, 0 when alone or
    unserved. The difference reward subtracts it from ``u``'s own rate (Wolpert and Tumer's
    difference rewards, with this model as the counterfactual).

    :param snr: (U, B) single-user SNR of each UAV's executed MA configuration on each BS.
    :param links: (U,) serving BS, -1 for unserved.
    :param weights: (U,) optional weight of each UAV's gain ``d_v`` in the sum (e.g. ``B / P_v``
        for SEE instead of rate).
    """
    u = len(links)
    served = links >= 0
    b = np.where(served, links, 0)
    n = np.bincount(links[served], minlength=num_bs)[b]  # (U,) users on the UAV's BS
    s = snr[np.arange(u), b]
    with np.errstate(divide="ignore", invalid="ignore"):
        d = np.where(n >= 2, np.log2(1 + s / np.maximum(n - 1, 1)) - np.log2(1 + s / n), 0.0)
    d = np.where(served, d, 0.0) * (1.0 if weights is None else weights)
    per_bs = np.bincount(b[served], weights=d[served], minlength=num_bs)
    return np.where(served, per_bs[b] - d, 0.0)


def hybrid_reward(o: SlotOutcome, options: EnvOptions) -> NDArray[np.float64]:
    """``hybrid``: the paper's hybrid reward of the individual SEE terms."""
    return hybrid(individual_see(o), options.reward_beta)


def difference_reward(o: SlotOutcome, options: EnvOptions) -> NDArray[np.float64]:
    """``difference``: the hybrid mix of each UAV's SEE minus the SEE its power share costs the
    UAVs served with it, in the same units (:func:`power_share_externality` weighted by
    ``B / P_v``)."""
    snr = o.config_gains * o.snr_scale  # (U, B) single-user SNRs
    num_bs = o.config_gains.shape[1]
    externality = power_share_externality(snr, o.links, num_bs, o.bandwidth_hz / o.power_w)
    return hybrid(individual_see(o) - externality / o.see_ref_bpj, options.reward_beta)


def register_reward(name: str, fn: RewardFn) -> None:
    """Make ``fn`` available as ``credit`` / ``train.credit: <name>`` (e.g. from a plugin,
    :mod:`sagin.plugins`), in :data:`sagin.config.REWARDS`.

    :raises ValueError: the name is taken.
    """
    REWARDS.register(name, fn)


def get_reward(name: str) -> RewardFn:
    """The reward function called ``name``.

    :raises ConfigError: an unknown name, naming the option and the registered rewards.
    """
    if name not in REWARDS:
        raise ConfigError(f"credit (train.credit): {REWARDS.unknown(name)}")
    # The table holds RewardFns only (register_reward); the configuration layer that owns it
    # cannot name the type.
    return cast(RewardFn, REWARDS.lookup(name))


register_reward("hybrid", hybrid_reward)
register_reward("difference", difference_reward)


def check_rewards(rewards: NDArray[np.float64], num_agents: int, slot: int) -> None:
    """Refuse a reward vector that is not (U,) finite values, naming the slot and the UAV."""
    if np.shape(rewards) != (num_agents,):
        raise ValueError(
            f"slot {slot}: the reward function returned shape {np.shape(rewards)}, not "
            f"({num_agents},)"
        )
    if not np.all(np.isfinite(rewards)):
        bad = int(np.flatnonzero(~np.isfinite(rewards))[0])
        raise FloatingPointError(
            f"slot {slot}: UAV {bad} got a non-finite reward ({rewards[bad]!r}); the "
            "configuration's physical values leave the model's numeric range"
        )
