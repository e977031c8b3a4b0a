"""Build the SB3 model of a learned variant, in one place.

MAPPO/IPPO take Table III (``config.train``), MADDPG ``config.maddpg``. ``train.py`` and
``benchmarks/bench_train.py`` both construct their models here, so a benchmark measures
exactly what training runs.
"""

from __future__ import annotations

import json
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.utils import LinearSchedule
from torch import nn

from policies.extractors import LocalGlobalExtractor
from policies.maddpg import MADDPG
from policies.mappo import IPPO, MAPPO
from sagin.config import ConfigError

if TYPE_CHECKING:
    from stable_baselines3.common.vec_env import VecEnv

    from sagin.config import Config

__all__ = [
    "AlgorithmSpec",
    "BuildOptions",
    "ModelFileError",
    "algorithm_class",
    "algorithm_spec",
    "load_model",
    "load_variant_model",
    "make_model",
    "register_algorithm",
    "serialized_entries",
]

_ACTIVATIONS: dict[str, type[nn.Module]] = {"tanh": nn.Tanh, "relu": nn.ReLU}


class BuildOptions(NamedTuple):
    """What :func:`make_model` passes an algorithm's builder besides the env and the config."""

    steps_per_mission: int
    """N slots per mission (a PPO rollout is ``train.episodes_per_update`` missions)."""
    seed: int | None
    device: str
    tensorboard_log: str | None
    num_bs: int | None = None
    """B for a centralized critic in place of the env's (None: read from the env)."""


Builder = Callable[["VecEnv", "Config", BuildOptions], BaseAlgorithm]
"""``build(env, config, options) -> model``: a fresh model of one algorithm."""


class AlgorithmSpec(NamedTuple):
    """A registered algorithm: its class (for ``load``) and how to build it from a config."""

    cls: type[BaseAlgorithm]
    build: Builder


_ALGORITHMS: dict[str, AlgorithmSpec] = {}


def register_algorithm(name: str, cls: type[BaseAlgorithm], build: Builder) -> None:
    """Make ``name`` an algorithm a variant can name (:func:`sagin.variants.register_variant`):
    ``train.py``, ``sagin.evaluate`` and the experiments then build, train, save and load it.

    :param cls: the SB3 algorithm class (its ``load`` restores saved models).
    :param build: ``build(env, config, options)`` returns a fresh model on the swarm VecEnv.
    :raises ValueError: ``name`` is taken.
    """
    if name in _ALGORITHMS:
        raise ValueError(f"algorithm {name!r} is already registered")
    _ALGORITHMS[name] = AlgorithmSpec(cls, build)


def algorithm_spec(algorithm: str) -> AlgorithmSpec:
    """The registered ``algorithm``; a clear error lists the names."""
    try:
        return _ALGORITHMS[algorithm]
    except KeyError:
        raise ValueError(
            f"algorithm must be one of {', '.join(map(repr, _ALGORITHMS))}, got {algorithm!r}"
        ) from None


def algorithm_class(algorithm: str) -> type[BaseAlgorithm]:
    """The class of a variant's ``algorithm`` (``mappo``, ``ippo``, ``maddpg`` or one
    registered with :func:`register_algorithm`)."""
    return algorithm_spec(algorithm).cls


def make_model(
    algorithm: str,
    env: VecEnv,
    config: Config,
    num_bs: int | None = None,
    steps_per_mission: int | None = None,
    seed: int | None = None,
    device: str = "auto",
    tensorboard_log: str | None = None,
) -> BaseAlgorithm:
    """A fresh model of ``algorithm`` on ``env`` (one sub-env per UAV) from ``config``, by
    the algorithm's registered builder.

    Only the configuration is mapped here; the centralized critics' layout (U agents, B BSs)
    is the algorithms' default, read from ``env`` (:func:`~policies.extractors.swarm_dims`).

    :param num_bs: B for the centralized critics (MAPPO, MADDPG) in place of the env's.
    :param steps_per_mission: N slots (``config.scenario.mission.num_slots`` if None); a PPO
        rollout is ``train.episodes_per_update`` missions.
    """
    spec = algorithm_spec(algorithm)
    n = config.scenario.mission.num_slots if steps_per_mission is None else steps_per_mission
    return spec.build(env, config, BuildOptions(n, seed, device, tensorboard_log, num_bs))


def _make_ppo(cls: type[MAPPO]) -> Builder:
    """The builder of MAPPO or IPPO from Table III (``config.train``)."""

    def build(env: VecEnv, config: Config, opts: BuildOptions) -> BaseAlgorithm:
        train = config.train
        if train.team_heads and config.scenario.mission.changing_swarm:
            raise ConfigError(
                "train.team_heads: the team's advantage averages every sub-environment, a UAV "
                "on the ground too (scenario.mission.late_joiners / early_leavers); use "
                "team_heads: false with a changing swarm"
            )
        policy_kwargs: dict[str, Any] = {
            "net_arch": {"pi": list(train.actor_hidden), "vf": list(train.critic_hidden)},
            "activation_fn": _ACTIVATIONS[train.activation],
            "value_normalization": train.value_normalization,
        }
        if train.actor_input == "global":
            policy_kwargs["features_extractor_class"] = LocalGlobalExtractor
        if train.link_head == "per_bs":
            columns = env.env_method("link_feature_columns", indices=[0])[0]
            policy_kwargs["link_head_columns"] = [[int(c) for c in row] for row in columns]
        if cls is MAPPO and opts.num_bs is not None:
            policy_kwargs["critic_extractor_kwargs"] = {"num_bs": opts.num_bs}
        learning_rate: float | LinearSchedule = train.learning_rate
        if train.learning_rate_final is not None:
            learning_rate = LinearSchedule(train.learning_rate, train.learning_rate_final, 1.0)
        return cls(
            "MultiInputPolicy",
            env,
            learning_rate=learning_rate,
            n_steps=opts.steps_per_mission * train.episodes_per_update,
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
            tensorboard_log=opts.tensorboard_log,
            seed=opts.seed,
            device=opts.device,
            verbose=0,
            myopic_heads=train.myopic_heads,
            team_heads=train.team_heads,
            ent_coef_final=train.ent_coef_final,
        )

    return build


def _make_maddpg(env: VecEnv, config: Config, opts: BuildOptions) -> BaseAlgorithm:
    """MADDPG-CSI from ``config.maddpg``, whose buffer and warm-up count swarm slots."""
    m, u = config.maddpg, env.num_envs
    if config.scenario.mission.changing_swarm:
        raise ConfigError(
            "scenario.mission.late_joiners / early_leavers: MADDPG's replay buffer has no "
            "inactive samples (a UAV on the ground); train a changing swarm with mappo or ippo"
        )
    # Every sub-env starts and ends a mission together, so a mission is N VecEnv steps.
    slots_per_mission = config.scenario.mission.num_slots
    critic_layout = {} if opts.num_bs is None else {"num_bs": opts.num_bs}
    return MADDPG(
        "MultiInputPolicy",
        env,
        learning_rate=m.actor_learning_rate,
        critic_learning_rate=m.critic_learning_rate,
        buffer_size=m.buffer_size * u,  # SB3 counts agent transitions
        learning_starts=m.learning_starts * u,  # and agent-steps
        batch_size=m.batch_size,
        tau=m.tau,
        gamma=m.gamma,
        train_freq=m.train_freq * (slots_per_mission if m.train_freq_unit == "mission" else 1),
        gradient_steps=m.gradient_steps,
        gumbel_temperature=m.gumbel_temperature,
        max_grad_norm=m.max_grad_norm,
        policy_kwargs={
            "net_arch": {"pi": list(m.actor_hidden), "qf": list(m.critic_hidden)},
            **critic_layout,
        },
        tensorboard_log=opts.tensorboard_log,
        seed=opts.seed,
        device=opts.device,
        verbose=0,
    )


register_algorithm("mappo", MAPPO, _make_ppo(MAPPO))
register_algorithm("ippo", IPPO, _make_ppo(IPPO))
register_algorithm("maddpg", MADDPG, _make_maddpg)


class ModelFileError(ValueError):
    """A model file that does not load: missing, truncated, foreign, for other spaces, or with
    entries this project would have to unpickle. The message names the file."""


MODEL_LOAD_ERRORS = (ValueError, KeyError, OSError, EOFError, RuntimeError, zipfile.BadZipFile)
"""What SB3's and torch's loading raise for a file that is not (or no longer) a model: a
truncated zip is ``BadZipFile``/``ValueError``, a zip without SB3's entries ``KeyError``, a
truncated tensor archive ``RuntimeError`` or ``EOFError``."""


def serialized_entries(path: str | Path) -> list[str]:
    """The entries of an SB3 model file's ``data`` that SB3 would unpickle (cloudpickle).

    :raises ModelFileError: not a zip with SB3's ``data`` entry (truncated, foreign).
    """
    try:
        with zipfile.ZipFile(path) as archive:
            data = json.loads(archive.read("data").decode())
    except (zipfile.BadZipFile, KeyError, OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ModelFileError(f"{path}: not an SB3 model file ({exc})") from None
    if not isinstance(data, dict):
        raise ModelFileError(f"{path}: not an SB3 model file (its data is no mapping)")
    return [k for k, v in data.items() if isinstance(v, dict) and ":serialized:" in v]


def load_model(
    algorithm: str,
    path: str | Path,
    env: VecEnv,
    config: Config,
    num_bs: int | None = None,
    steps_per_mission: int | None = None,
    device: str = "auto",
    **load_kwargs: Any,
) -> BaseAlgorithm:
    """Load a model file without running code from it.

    SB3's ``load`` unpickles every ``:serialized:`` entry of the file's ``data`` (classes,
    spaces, schedules, the last observation): a crafted file executes code there. Here each of
    those entries is supplied by the project instead (``custom_objects``), taken from a fresh
    model built from ``config`` on ``env`` as ``train.py`` builds it, so nothing in the file is
    unpickled; an entry the project does not build is refused. The weights are read by
    ``torch.load(weights_only=True)`` (SB3), which loads tensors only. What stays trusted:
    the file's plain JSON values (numbers, strings) and its tensors (README, "Trust").
    ``num_bs`` and ``steps_per_mission`` as :func:`make_model`.

    :raises ModelFileError: not a model file (or not one of this environment's spaces), or an
        entry the project would have to unpickle.
    """
    names = serialized_entries(path)
    fresh = make_model(algorithm, env, config, num_bs, steps_per_mission, device=device)
    unknown = [k for k in names if not hasattr(fresh, k)]
    if unknown:
        raise ModelFileError(
            f"{path}: holds serialized entries this project does not build ({', '.join(unknown)});"
            " refusing to unpickle them"
        )
    custom = {k: getattr(fresh, k) for k in names}
    try:
        return algorithm_class(algorithm).load(
            path, env=env, device=device, custom_objects=custom, **load_kwargs
        )
    except MODEL_LOAD_ERRORS as exc:
        raise ModelFileError(f"{path}: not a loadable model ({exc})") from None


def load_variant_model(
    variant_name: str, path: str | Path, config: Config, device: str = "cpu"
) -> BaseAlgorithm:
    """:func:`load_model` of a run's model file from the run's variant and configuration
    (``config.yaml``), on a fresh training VecEnv of that variant (for evaluation: the
    caller steps its own environment).

    :raises ModelFileError: as :func:`load_model`.
    """
    from sagin.env.vec import SwarmVecEnv
    from sagin.variants import get_variant

    serialized_entries(path)  # a file that is no model fails before any environment is built
    variant = get_variant(variant_name)
    vec = SwarmVecEnv(config, variant.env_options(config, true_metrics=False))
    return load_model(variant.algorithm, path, vec, config, device=device)
