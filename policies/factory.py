"""Build the SB3 model of a learned variant from Table III, in one place.

``train.py`` and ``benchmarks/bench_train.py`` both construct their models here, so a
benchmark measures exactly what training runs.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from torch import nn

from policies.mappo import IPPO, MAPPO

if TYPE_CHECKING:
    from stable_baselines3.common.vec_env import VecEnv

    from sagin.config import TrainConfig

__all__ = ["algorithm_class", "make_model"]

_ACTIVATIONS: dict[str, type[nn.Module]] = {"tanh": nn.Tanh, "relu": nn.ReLU}


def algorithm_class(algorithm: str) -> type[MAPPO]:
    """The class of a variant's ``algorithm`` (``mappo`` or ``ippo``)."""
    try:
        return {"mappo": MAPPO, "ippo": IPPO}[algorithm]
    except KeyError:
        raise ValueError(f"algorithm must be 'mappo' or 'ippo', got {algorithm!r}") from None


def make_model(
    algorithm: str,
    env: VecEnv,
    train: TrainConfig,
    num_bs: int,
    steps_per_mission: int,
    seed: int | None = None,
    device: str = "auto",
    tensorboard_log: str | None = None,
) -> MAPPO:
    """A fresh MAPPO/IPPO with Table III's hyperparameters on ``env`` (one sub-env per UAV).

    :param num_bs: B, for the centralized critic's view of the global state (MAPPO).
    :param steps_per_mission: N slots; a rollout is ``train.episodes_per_update`` missions.
    """
    cls = algorithm_class(algorithm)
    policy_kwargs: dict[str, Any] = {
        "net_arch": {"pi": list(train.actor_hidden), "vf": list(train.critic_hidden)},
        "activation_fn": _ACTIVATIONS[train.activation],
        "value_normalization": train.value_normalization,
    }
    if cls is MAPPO:
        policy_kwargs["critic_extractor_kwargs"] = {"num_agents": env.num_envs, "num_bs": num_bs}
    return cls(
        "MultiInputPolicy",
        env,
        learning_rate=train.learning_rate,
        n_steps=steps_per_mission * train.episodes_per_update,
        batch_size=train.batch_size,
        n_epochs=train.n_epochs,
        gamma=train.gamma,
        gae_lambda=train.gae_lambda,
        clip_range=train.clip_range,
        clip_range_vf=train.clip_range_vf,
        ent_coef=train.ent_coef,
        vf_coef=train.vf_coef,
        target_kl=train.target_kl,
        policy_kwargs=policy_kwargs,
        tensorboard_log=tensorboard_log,
        seed=seed,
        device=device,
        verbose=0,
    )
