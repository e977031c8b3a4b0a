"""The BenchMARL arm of ``benchmarks/mpe_spread.py``: BenchMARL's MAPPO on simple_spread.

Imported only by the BenchMARL environment's interpreter (BenchMARL needs torchrl < 0.12,
the dev environment has 0.15; see the Makefile's ``test-benchmarl``). The task follows
BenchMARL's "extending: task" recipe, as ``examples/benchmarl_mappo.py`` does for the swarm:
TorchRL's ``PettingZooWrapper`` around mpe2's ``simple_spread_v3`` ParallelEnv, one group
of agents, the actor on each agent's observation, the critic on ``state()``. Its classes are
at module level because BenchMARL pickles the task.
"""

from __future__ import annotations

import tempfile
import time
from collections.abc import Callable
from typing import Any

import torch
from benchmarl.algorithms import MappoConfig
from benchmarl.environments import Task, TaskClass
from benchmarl.experiment import Callback, Experiment, ExperimentConfig
from benchmarl.models.mlp import MlpConfig
from tensordict import TensorDictBase
from torchrl.data import Composite
from torchrl.envs import EnvBase
from torchrl.envs.libs.pettingzoo import PettingZooWrapper

from examples.train_mpe import EPISODE_STEPS, SpreadRun, make_env

__all__ = ["Record", "SpreadTask", "SpreadTaskClass", "train"]


def make_torchrl_env(num_agents: int, seed: int | None, device: Any) -> PettingZooWrapper:
    """simple_spread_v3 as a TorchRL env with its ``state()`` under ``"state"``."""
    return PettingZooWrapper(
        make_env(num_agents), return_state=True, categorical_actions=True, seed=seed,
        device=device,
    )  # fmt: skip


class SpreadTaskClass(TaskClass):
    """simple_spread for BenchMARL (``config``: ``num_agents``): critic on ``state``."""

    def get_env_fun(
        self, num_envs: int, continuous_actions: bool, seed: int | None, device: Any
    ) -> Callable[[], EnvBase]:
        num_agents = int(self.config.get("num_agents", 3))
        return lambda: make_torchrl_env(num_agents, seed, device)

    def supports_continuous_actions(self) -> bool:
        return False

    def supports_discrete_actions(self) -> bool:
        return True

    def has_render(self, env: EnvBase) -> bool:
        return False

    def max_steps(self, env: EnvBase) -> int:
        return EPISODE_STEPS

    def group_map(self, env: EnvBase) -> dict[str, list[str]]:
        return dict(env.group_map)

    def observation_spec(self, env: EnvBase) -> Composite:
        spec = env.observation_spec.clone()
        for group in self.group_map(env):
            for key in list(spec[group].keys()):
                if key != "observation":
                    del spec[group][key]
        del spec["state"]
        return spec

    def info_spec(self, env: EnvBase) -> Composite | None:
        return None

    def action_mask_spec(self, env: EnvBase) -> Composite | None:
        return None

    def state_spec(self, env: EnvBase) -> Composite | None:
        return Composite({"state": env.observation_spec["state"].clone()})

    def action_spec(self, env: EnvBase) -> Composite:
        return env.full_action_spec

    @staticmethod
    def env_name() -> str:
        return "mpe2"


class SpreadTask(Task):
    """The task enum (``SpreadTask.SIMPLE_SPREAD.get_task(config={"num_agents": 3})``)."""

    SIMPLE_SPREAD: Any = None  # an enum member (typed: BenchMARL ships no types)

    @staticmethod
    def associated_class() -> type[TaskClass]:
        return SpreadTaskClass


class Record(Callback):
    """Every finished episode's per-agent return, with the frames collected when it ended."""

    def __init__(self) -> None:
        super().__init__()
        self.frames = 0.0
        self.returns: list[tuple[float, float]] = []

    def on_batch_collected(self, batch: TensorDictBase) -> None:
        self.frames += float(batch.numel())
        for group in self.experiment.group_map:
            done = batch["next", group, "done"]
            for r in batch["next", group, "episode_reward"][done].tolist():
                self.returns.append((self.frames, float(r)))


def train(run: SpreadRun) -> dict[str, float]:
    """BenchMARL MAPPO with ``run``'s budget and settings; ``mean_return`` over the episodes
    of the last tenth of the frames, ``frames``, ``wall_s``."""
    start = time.perf_counter()
    exp = ExperimentConfig.get_from_yaml()
    exp.sampling_device = exp.train_device = exp.buffer_device = "cpu"
    exp.gamma, exp.lr = run.gamma, run.learning_rate
    exp.max_n_frames, exp.max_n_iters = run.frames, None
    exp.on_policy_collected_frames_per_batch = run.frames_per_batch
    exp.on_policy_n_envs_per_worker = run.copies
    exp.on_policy_minibatch_size = max(1, run.frames_per_batch // run.minibatches)
    exp.on_policy_n_minibatch_iters = run.n_epochs * run.minibatches
    exp.clip_grad_norm, exp.clip_grad_val = True, 0.5
    exp.evaluation, exp.render, exp.loggers = False, False, []
    exp.create_json, exp.checkpoint_interval, exp.checkpoint_at_end = False, 0, False
    folder = tempfile.TemporaryDirectory(prefix="benchmarl-")  # its run folder, not kept
    exp.save_folder = folder.name
    algo = MappoConfig.get_from_yaml()
    algo.clip_epsilon, algo.entropy_coef, algo.critic_coef = 0.2, run.ent_coef, 0.5
    algo.lmbda = run.gae_lambda
    mlp = MlpConfig(
        num_cells=list(run.hidden), activation_class=torch.nn.Tanh, layer_class=torch.nn.Linear
    )
    record = Record()
    experiment = Experiment(
        task=SpreadTask.SIMPLE_SPREAD.get_task(config={"num_agents": run.num_agents}),
        algorithm_config=algo,
        model_config=mlp,
        critic_model_config=mlp,
        seed=run.seed,
        config=exp,
        callbacks=[record],
    )
    with folder:
        experiment.run()
    wall = time.perf_counter() - start
    last = [r for f, r in record.returns if f > 0.9 * record.frames]
    last = last or [r for _, r in record.returns]
    mean = sum(last) / len(last) if last else float("nan")
    return {"mean_return": mean, "frames": record.frames, "wall_s": wall}
