"""BenchMARL's MAPPO on the swarm: a custom BenchMARL task over the PettingZoo env.

    pip install -c constraints-cpu.txt -e ".[benchmarl]"     # not with [dev]: see below
    python -m examples.benchmarl_mappo --iterations 5 --set scenario.uav.count=3

BenchMARL adds a task as a :class:`~benchmarl.environments.Task` enum whose associated
:class:`~benchmarl.environments.TaskClass` builds a TorchRL env and names its specs
(BenchMARL's "extending: task" recipe); here the TorchRL env is TorchRL's own
``PettingZooWrapper`` around the swarm's PettingZoo env. MAPPO then trains one shared actor
on each UAV's ``local`` features and one shared centralized critic on the global state
(``state()``, eq. uav_state_feature), masking actions with the env's masks.

BenchMARL's discrete policies are one categorical per agent (``action_spec.space.n``), so
:class:`JointDiscreteSwarm` presents the swarm's ``MultiDiscrete [K_dir, B, N_sh]`` as one
``Discrete(K_dir * B * N_sh)`` (288 joint actions in the paper's ``shift`` MA mode; the
per-antenna mode's product is far too large, so it is refused) with the mask of a joint
action the product of its sub-actions' masks: exact, since every mask is per dimension. The
env keeps ``invalid_action="raise"``, so a run that completes has drawn only allowed actions.

Why not in ``[dev]``: BenchMARL 1.5.2 asks for ``torchrl>=0.10,<0.12`` and the dev extra for
``torchrl>=0.15`` (TorchRL's own test, tests/test_torchrl.py, passes on 0.11.1 as well); and
it asks for ``torchvision``, whose PyPI wheel (0.28.0 for torch 2.13.0) is a CUDA build that
raises on import with the CPU torch (``operator torchvision::nms does not exist``). Nothing
here imports torchvision, so training works regardless.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from benchmarl.algorithms import MappoConfig
from benchmarl.environments import Task, TaskClass
from benchmarl.experiment import Callback, Experiment, ExperimentConfig
from benchmarl.models.mlp import MlpConfig
from gymnasium import spaces
from numpy.typing import NDArray
from pettingzoo import ParallelEnv
from tensordict import TensorDictBase
from torchrl.data import Composite
from torchrl.envs import EnvBase
from torchrl.envs.libs.pettingzoo import PettingZooWrapper

from sagin.config import load_config
from sagin.env.parallel import SwarmParallelEnv
from sagin.variants import get_variant

MAX_JOINT_ACTIONS = 4096
"""Largest ``prod(nvec)`` :class:`JointDiscreteSwarm` accepts (one logit per joint action)."""


class JointDiscreteSwarm(ParallelEnv):
    """The swarm's PettingZoo env with one ``Discrete(prod(nvec))`` action per agent.

    Per agent: observation ``{"observation": local (D_local,) float32, "action_mask":
    MultiBinary(prod(nvec))}`` (the global state is ``state()``); joint action ``a`` =
    ``np.ravel_multi_index(sub_actions, nvec)``; rewards, truncations, infos and ``state()``
    are the wrapped env's.

    :param env: a :class:`SwarmParallelEnv` built with ``mask_format="flat"``.
    """

    metadata: dict[str, Any] = {"render_modes": [], "name": "sagin_swarm_joint_v0"}  # noqa: RUF012

    def __init__(self, env: SwarmParallelEnv) -> None:
        if env.mask_format != "flat":
            raise ValueError("JointDiscreteSwarm needs a SwarmParallelEnv with mask_format='flat'")
        self.env = env
        self.nvec = env.action_space(env.possible_agents[0]).nvec.copy()
        self.n = int(np.prod(self.nvec))
        if self.n > MAX_JOINT_ACTIONS:
            raise ValueError(
                f"{self.n} joint actions (nvec {self.nvec.tolist()}): too many for one "
                "categorical; use the 'shift' MA mode"
            )
        self._split = np.cumsum(self.nvec)[:-1]
        self.possible_agents = env.possible_agents[:]
        self.agents: list[str] = []
        self.render_mode = None
        self.observation_spaces = {
            a: spaces.Dict(
                {
                    "observation": env.observation_space(a)["observation"]["local"],
                    "action_mask": spaces.MultiBinary(self.n),
                }
            )
            for a in self.possible_agents
        }
        self.action_spaces = {a: spaces.Discrete(self.n) for a in self.possible_agents}
        self.state_space = env.state_space

    def observation_space(self, agent: str) -> spaces.Dict:
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Discrete:
        return self.action_spaces[agent]

    def joint_mask(self, flat_mask: NDArray[Any]) -> NDArray[np.int8]:
        """(sum(nvec),) per-dimension mask -> (prod(nvec),) mask of the joint actions."""
        joint = np.ones((), np.int8)
        for part in np.split(flat_mask.astype(np.int8), self._split):
            joint = np.multiply.outer(joint, part)
        return joint.reshape(-1)

    def _obs(self, obs: dict[str, dict[str, Any]]) -> dict[str, dict[str, Any]]:
        return {
            a: {
                "observation": o["observation"]["local"],
                "action_mask": self.joint_mask(o["action_mask"]),
            }
            for a, o in obs.items()
        }

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, dict[str, Any]], dict[str, dict[str, Any]]]:
        obs, infos = self.env.reset(seed=seed, options=options)
        self.agents = self.env.agents[:]
        return self._obs(obs), infos

    def step(self, actions: dict[str, Any]) -> tuple[Any, Any, Any, Any, Any]:
        sub = {
            a: np.array(np.unravel_index(int(np.asarray(x).reshape(())), self.nvec), np.int64)
            for a, x in actions.items()
        }
        obs, rewards, terminations, truncations, infos = self.env.step(sub)
        self.agents = self.env.agents[:]
        return self._obs(obs), rewards, terminations, truncations, infos

    def state(self) -> NDArray[np.float32]:
        return self.env.state()

    def close(self) -> None:
        self.env.close()


def make_torchrl_env(
    config: dict[str, Any], seed: int | None = None, device: Any = "cpu"
) -> PettingZooWrapper:
    """The swarm as a TorchRL env: ``config`` holds ``profile``, ``overrides`` and ``variant``."""
    cfg = load_config(config.get("profile", "quick"), overrides=config.get("overrides"))
    options = get_variant(config.get("variant", "mappo-rbhr-csi")).env_options(cfg)
    swarm = SwarmParallelEnv(cfg, options, mask_format="flat", flat_infos=True)
    return PettingZooWrapper(
        JointDiscreteSwarm(swarm),
        return_state=True,
        use_mask=True,
        categorical_actions=True,
        seed=seed,
        device=device,
    )


class SwarmTaskClass(TaskClass):
    """BenchMARL's view of the swarm: specs of the TorchRL env, one group ``uav``.

    The actor's input is ``(uav, observation)`` (each UAV's ``local`` features); the
    critic's is ``state``.
    """

    def get_env_fun(
        self, num_envs: int, continuous_actions: bool, seed: int | None, device: Any
    ) -> Callable[[], EnvBase]:
        config = dict(self.config)
        return lambda: make_torchrl_env(config, seed, device)

    def supports_continuous_actions(self) -> bool:
        return False

    def supports_discrete_actions(self) -> bool:
        return True

    def has_render(self, env: EnvBase) -> bool:
        return False

    def max_steps(self, env: EnvBase) -> int:
        cfg = self.config
        return load_config(cfg["profile"], overrides=cfg["overrides"]).scenario.mission.num_slots

    def group_map(self, env: EnvBase) -> dict[str, list[str]]:
        return env.group_map

    def _group_entries(self, env: EnvBase, keep: str) -> Composite:
        spec = env.observation_spec.clone()
        for group in self.group_map(env):
            for key in list(spec[group].keys()):
                if key != keep:
                    del spec[group][key]
            if spec[group].is_empty():
                del spec[group]
        if "state" in spec.keys():
            del spec["state"]
        return spec

    def observation_spec(self, env: EnvBase) -> Composite:
        return self._group_entries(env, "observation")

    def info_spec(self, env: EnvBase) -> Composite | None:
        spec = self._group_entries(env, "info")
        return spec if not spec.is_empty() else None

    def action_mask_spec(self, env: EnvBase) -> Composite | None:
        spec = self._group_entries(env, "action_mask")
        return spec if not spec.is_empty() else None

    def state_spec(self, env: EnvBase) -> Composite | None:
        return Composite({"state": env.observation_spec["state"].clone()})

    def action_spec(self, env: EnvBase) -> Composite:
        return env.full_action_spec

    @staticmethod
    def env_name() -> str:
        return "sagin"


class SwarmTask(Task):
    """The swarm as a BenchMARL task enum (``SwarmTask.SWARM.get_task(config={...})``)."""

    SWARM = None

    @staticmethod
    def associated_class() -> type[TaskClass]:
        return SwarmTaskClass


class Record(Callback):
    """Per iteration: the mean return of the missions that ended and the mean losses."""

    def __init__(self) -> None:
        super().__init__()
        self.rows: list[dict[str, float]] = []

    def on_batch_collected(self, batch: TensorDictBase) -> None:
        done = batch["next", "uav", "done"]
        ret = batch["next", "uav", "episode_reward"][done]
        self.rows.append(
            {
                "frames": float(batch.numel()),
                "episodes": float(done.any(-2).sum()),  # missions that ended in the batch
                "episode_return_mean": float(ret.mean()) if ret.numel() else math.nan,
            }
        )

    def on_train_end(self, training_td: TensorDictBase, group: str) -> None:
        for key in ("loss_objective", "loss_critic", "loss_entropy"):
            if key in training_td.keys():
                self.rows[-1][key] = float(training_td[key].float().mean())


def build_experiment(
    profile: str = "quick",
    overrides: Sequence[str] = (),
    variant: str = "mappo-rbhr-csi",
    iterations: int = 5,
    frames_per_batch: int | None = None,
    minibatch_size: int | None = None,
    minibatch_iters: int | None = None,
    seed: int = 0,
    save_folder: str | None = None,
    callbacks: Sequence[Callback] = (),
) -> Experiment:
    """BenchMARL MAPPO on the swarm, hyperparameters from the profile's ``train:`` keys.

    :param profile: the sagin profile (``quick``: 5 UAVs, 40 slots).
    :param overrides: ``dotted.key=value`` config overrides (e.g. ``scenario.uav.count=3``).
    :param variant: the sagin variant whose environment options are used.
    :param iterations: collection-and-training iterations.
    :param frames_per_batch: env steps (slots) collected per iteration; None:
        ``train.episodes_per_update`` missions.
    :param minibatch_size: samples (slots) per minibatch; None: ``train.batch_size``.
    :param minibatch_iters: minibatch updates per iteration; None: ``train.n_epochs`` passes.
    :param seed: the experiment's seed.
    :param save_folder: where BenchMARL writes its run folder (its ``config.pkl``; created if
        missing; None: the current folder).
    :param callbacks: BenchMARL callbacks (e.g. :class:`Record`).
    """
    cfg = load_config(profile, overrides=list(overrides))
    tr = cfg.train
    frames = frames_per_batch or tr.episodes_per_update * cfg.scenario.mission.num_slots
    minibatch = min(minibatch_size or tr.batch_size, frames)
    exp = ExperimentConfig.get_from_yaml()
    exp.sampling_device = exp.train_device = exp.buffer_device = "cpu"
    exp.gamma = tr.gamma
    exp.lr = tr.learning_rate
    exp.max_n_iters = iterations
    exp.max_n_frames = None
    exp.on_policy_collected_frames_per_batch = frames
    exp.on_policy_n_envs_per_worker = 1
    exp.on_policy_minibatch_size = minibatch
    exp.on_policy_n_minibatch_iters = minibatch_iters or tr.n_epochs * -(-frames // minibatch)
    exp.evaluation = False
    exp.render = False
    exp.loggers = []
    exp.create_json = False
    exp.checkpoint_interval = 0
    exp.checkpoint_at_end = False
    if save_folder is not None:
        Path(save_folder).mkdir(parents=True, exist_ok=True)
    exp.save_folder = save_folder
    algo = MappoConfig.get_from_yaml()
    algo.clip_epsilon = tr.clip_range
    algo.entropy_coef = tr.ent_coef
    algo.critic_coef = tr.vf_coef
    algo.lmbda = tr.gae_lambda
    activation = torch.nn.Tanh if tr.activation == "tanh" else torch.nn.ReLU
    actor, critic = (
        MlpConfig(num_cells=list(cells), activation_class=activation, layer_class=torch.nn.Linear)
        for cells in (tr.actor_hidden, tr.critic_hidden)
    )
    task = SwarmTask.SWARM.get_task(
        config={"profile": profile, "overrides": list(overrides), "variant": variant}
    )
    return Experiment(
        task=task,
        algorithm_config=algo,
        model_config=actor,
        critic_model_config=critic,
        seed=seed,
        config=exp,
        callbacks=list(callbacks),
    )


def main(argv: Sequence[str] | None = None) -> list[dict[str, float]]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--profile", default="quick")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    parser.add_argument("--variant", default="mappo-rbhr-csi")
    parser.add_argument("--iterations", type=int, default=5)
    parser.add_argument("--frames-per-batch", type=int, default=None)
    parser.add_argument("--minibatch-size", type=int, default=None)
    parser.add_argument("--minibatch-iters", type=int, default=None)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--save-folder", default="logs/benchmarl")
    args = parser.parse_args(argv)
    record = Record()
    experiment = build_experiment(
        args.profile, args.set, args.variant, args.iterations, args.frames_per_batch,
        args.minibatch_size, args.minibatch_iters, args.seed, args.save_folder, [record],
    )  # fmt: skip
    experiment.run()
    for i, row in enumerate(record.rows, 1):
        print(f"iteration={i} " + " ".join(f"{k}={v:.4g}" for k, v in row.items()), flush=True)
    return record.rows


if __name__ == "__main__":
    main()
