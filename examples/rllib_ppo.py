"""RLlib PPO on the swarm: the PettingZoo env through RLlib's ``ParallelPettingZooEnv``.

    pip install -c constraints-cpu.txt -e ".[rllib]"
    python -m examples.rllib_ppo --iterations 5 --set scenario.uav.count=3

Every UAV is an agent of one RLlib multi-agent env, all mapped to one shared policy
(parameter sharing, as IPPO; RLlib's PPO has no centralized critic, so its value function
reads the same ``local`` features as the actor). RLlib's new API stack masks actions the way
its own example does (``ray.rllib.examples.rl_modules.classes.action_masking_rlm``): the
observation is a Dict ``{"observations": Box, "action_mask": Box}`` and the RLModule adds
``log(mask)`` to the action logits. The swarm's MultiDiscrete ``[K_dir, B, N_sh]`` is one
multi-categorical distribution over ``sum(nvec)`` logits, so the env's flat mask
(``mask_format="flat"``) lines up with them one to one. The env keeps its default
``invalid_action="raise"``: a run that completes has drawn only allowed actions.

:class:`RLlibSwarm` is the small adapter that gives RLlib that observation layout: ``local``
as ``observations`` and the flat mask as float32, the rest of the env unchanged. It is also a
PettingZoo ``ParallelEnv``, so any other library that expects ``{"observations",
"action_mask"}`` can take it.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv
from ray.rllib.algorithms.ppo import PPOConfig
from ray.rllib.core.rl_module.multi_rl_module import MultiRLModuleSpec
from ray.rllib.core.rl_module.rl_module import RLModuleSpec
from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv
from ray.rllib.examples.rl_modules.classes.action_masking_rlm import ActionMaskingTorchRLModule
from ray.tune.registry import register_env

from sagin.config import load_config
from sagin.env.parallel import SwarmParallelEnv
from sagin.variants import get_variant

ENV_NAME = "sagin_swarm_rllib"
POLICY = "shared"


class RLlibSwarm(ParallelEnv):
    """The swarm's PettingZoo env with RLlib's action-masking observation layout.

    Per agent: ``{"observations": local (D_local,) float32, "action_mask": (sum(nvec),)
    float32 in {0, 1}}``; actions, rewards, truncations and (flat) infos are the wrapped
    env's. The action spaces are plain ``MultiDiscrete`` (the RLModule masks; a space that
    samples within the mask would hold a reference to the env in every copy RLlib makes).

    :param env: a :class:`SwarmParallelEnv` built with ``mask_format="flat"``.
    """

    metadata: dict[str, Any] = {"render_modes": [], "name": "sagin_swarm_rllib_v0"}  # noqa: RUF012

    def __init__(self, env: SwarmParallelEnv) -> None:
        if env.mask_format != "flat":
            raise ValueError("RLlibSwarm needs a SwarmParallelEnv with mask_format='flat'")
        self.env = env
        self.possible_agents = env.possible_agents[:]
        self.agents: list[str] = []
        self.render_mode = None
        self.observation_spaces = {}
        self.action_spaces = {}
        for agent in self.possible_agents:
            inner = env.observation_space(agent)
            local = inner["observation"]["local"]
            n = inner["action_mask"].n
            self.observation_spaces[agent] = spaces.Dict(
                {
                    "observations": spaces.Box(local.low, local.high, local.shape, local.dtype),
                    "action_mask": spaces.Box(0.0, 1.0, (int(np.prod(n)),), np.float32),
                }
            )
            self.action_spaces[agent] = spaces.MultiDiscrete(env.action_space(agent).nvec)

    def observation_space(self, agent: str) -> spaces.Dict:
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.MultiDiscrete:
        return self.action_spaces[agent]

    def _obs(self, obs: dict[str, dict[str, Any]]) -> dict[str, dict[str, np.ndarray]]:
        return {
            a: {
                "observations": o["observation"]["local"],
                "action_mask": o["action_mask"].astype(np.float32),
            }
            for a, o in obs.items()
        }

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, dict[str, np.ndarray]], dict[str, dict[str, Any]]]:
        obs, infos = self.env.reset(seed=seed, options=options)
        self.agents = self.env.agents[:]
        return self._obs(obs), infos

    def step(self, actions: dict[str, Any]) -> tuple[Any, Any, Any, Any, Any]:
        obs, rewards, terminations, truncations, infos = self.env.step(actions)
        self.agents = self.env.agents[:]
        return self._obs(obs), rewards, terminations, truncations, infos

    def close(self) -> None:
        self.env.close()


def make_env(env_config: dict[str, Any]) -> ParallelPettingZooEnv:
    """RLlib's env creator: ``env_config`` holds ``profile``, ``overrides`` and ``variant``."""
    cfg = load_config(env_config.get("profile", "quick"), overrides=env_config.get("overrides"))
    options = get_variant(env_config.get("variant", "mappo-rbhr-csi")).env_options(cfg)
    swarm = SwarmParallelEnv(cfg, options, mask_format="flat", flat_infos=True)
    return ParallelPettingZooEnv(RLlibSwarm(swarm))


def build_config(
    profile: str = "quick",
    overrides: Sequence[str] = (),
    variant: str = "mappo-rbhr-csi",
    train_batch_size: int | None = None,
    minibatch_size: int | None = None,
    num_epochs: int | None = None,
    seed: int = 0,
) -> PPOConfig:
    """RLlib PPO on the swarm, one shared masked policy, sampling in the driver process.

    The PPO hyperparameters are the profile's ``train:`` keys (Table III: learning rate,
    gamma, GAE lambda, clip range, entropy and value coefficients, actor widths; the swarm's
    env of ``variant``); RLlib's KL penalty stays its own (SB3's ``target_kl`` stops early
    instead), and its value-loss clip is lifted: the swarm's returns are in the hundreds,
    where RLlib's default of 10 would cut the critic's gradient.

    :param profile: the sagin profile (``quick``: 5 UAVs, 40 slots).
    :param overrides: ``dotted.key=value`` config overrides (e.g. ``scenario.uav.count=3``).
    :param variant: the sagin variant whose environment options are used (``mappo-rbhr-csi``:
        perfect CSI; ``mappo-rbhr-ckm`` builds or loads the channel knowledge map).
    :param train_batch_size: env steps (slots) sampled per iteration; a mission is ``N`` of
        them (40 in every profile), each with one step of each of the ``U`` agents. None:
        ``train.episodes_per_update`` missions.
    :param minibatch_size: steps of the shared module (agent steps) per SGD minibatch; None:
        ``train.batch_size``; at most ``train_batch_size``.
    :param num_epochs: SGD passes over each batch; None: ``train.n_epochs``.
    :param seed: RLlib's seed.
    """
    cfg = load_config(profile, overrides=list(overrides))
    tr = cfg.train
    batch = train_batch_size or tr.episodes_per_update * cfg.scenario.mission.num_slots
    # RLlib refuses a minibatch larger than the batch (it compares the two step counts).
    minibatch = min(minibatch_size or tr.batch_size, batch)
    register_env(ENV_NAME, make_env)
    return (
        PPOConfig()
        .environment(
            ENV_NAME,
            env_config={"profile": profile, "overrides": list(overrides), "variant": variant},
        )
        # Sampling and learning in this process: no env-runner or learner actors to start.
        .env_runners(num_env_runners=0, num_envs_per_env_runner=1)
        .learners(num_learners=0)
        .multi_agent(
            policies={POLICY},
            policy_mapping_fn=lambda agent_id, episode, **kwargs: POLICY,
        )
        .rl_module(
            rl_module_spec=MultiRLModuleSpec(
                rl_module_specs={
                    POLICY: RLModuleSpec(
                        module_class=ActionMaskingTorchRLModule,
                        model_config={
                            "fcnet_hiddens": list(tr.actor_hidden),
                            "fcnet_activation": tr.activation,
                        },
                    )
                }
            )
        )
        .training(
            train_batch_size_per_learner=batch,
            minibatch_size=minibatch,
            num_epochs=num_epochs or tr.n_epochs,
            lr=tr.learning_rate,
            gamma=tr.gamma,
            lambda_=tr.gae_lambda,
            clip_param=tr.clip_range,
            entropy_coeff=tr.ent_coef,
            vf_loss_coeff=tr.vf_coef,
            vf_clip_param=math.inf,
        )
        .debugging(seed=seed)
    )


def summarize(result: dict[str, Any]) -> dict[str, float]:
    """The numbers of one ``Algorithm.train()`` result that say it trained (NaN if absent).

    ``episode_return_mean`` is RLlib's: the mission's rewards summed over slots and agents.
    """
    runners = result.get("env_runners", {})
    learner = result.get("learners", {}).get(POLICY, {})

    def number(d: dict[str, Any], key: str) -> float:
        v = d.get(key, math.nan)
        return float(sum(v.values())) if isinstance(v, dict) else float(v)  # per agent: summed

    return {
        "iteration": number(result, "training_iteration"),
        "env_steps": number(runners, "num_env_steps_sampled_lifetime"),
        "agent_steps": number(runners, "num_agent_steps_sampled_lifetime"),
        "episodes": number(runners, "num_episodes_lifetime"),
        "episode_return_mean": number(runners, "episode_return_mean"),
        "total_loss": number(learner, "total_loss"),
        "policy_loss": number(learner, "policy_loss"),
        "entropy": number(learner, "entropy"),
    }


def main(argv: Sequence[str] | None = None) -> list[dict[str, float]]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--profile", default="quick")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    parser.add_argument("--variant", default="mappo-rbhr-csi")
    parser.add_argument("--iterations", type=int, default=5)
    parser.add_argument("--train-batch-size", type=int, default=None)
    parser.add_argument("--minibatch-size", type=int, default=None)
    parser.add_argument("--num-epochs", type=int, default=None)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    config = build_config(
        args.profile, args.set, args.variant, args.train_batch_size, args.minibatch_size,
        args.num_epochs, seed=args.seed,
    )  # fmt: skip
    algo = config.build_algo()
    out = []
    try:
        for _ in range(args.iterations):
            row = summarize(algo.train())
            print(" ".join(f"{k}={v:.4g}" for k, v in row.items()), flush=True)
            out.append(row)
    finally:
        algo.stop()
    return out


if __name__ == "__main__":
    main()
