"""Learner-only cost: MAPPO against MaskablePPO, both on a zero-cost env (issue: MAPPO learner).

The environment's step cost left out, measures in one run the agent-steps per second of
``MAPPO.learn`` as ``train.py`` builds it (``make_model``, Table III, one mission per update)
and of sb3-contrib ``MaskablePPO.learn`` (``time_training`` of ``bench_env.py``, the paper's
network sizes), both on ``ZeroCostVecEnv`` with the paper env's spaces, and prints their ratio
(the learner-only ratio). MAPPO runs on two zero-cost envs:

* ``slot-shared``: one random global state per swarm slot, the same for its U agents, as
  ``SwarmVecEnv`` emits it (the centralized critic encodes each slot's state once);
* ``independent``: ``ZeroCostVecEnv`` itself, a different global state for every agent (no
  two samples alike: the critic's worst case, U per-agent encodings per sample).

MaskablePPO's cost does not depend on the observations' values. The timings alternate between
the models over ``--rounds`` rounds (the machine may be shared) and report medians; MAPPO's
epochs per update are printed because its KL early stop could end an update early.

    python benchmarks/bench_learner.py [--algo mappo-rbhr-csi] [--updates 3] [--rounds 3]
"""

from __future__ import annotations

import os
import sys

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # as train.py does

import argparse
import warnings
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.vec_env import VecEnv
from torch.utils.flop_counter import FlopCounterMode

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_env import ZeroCostVecEnv, time_learn, time_training

from policies.factory import make_model
from sagin.ckm.map import load_or_build
from sagin.config import Config, load_config
from sagin.config.loading import PROFILES
from sagin.env.vec import SwarmVecEnv
from sagin.phy.scenario import build_scenario
from sagin.variants import get_variant

ZERO_COST_ENVS = ("slot-shared", "independent")


class SlotSharedZeroCostVecEnv(ZeroCostVecEnv):
    """:class:`ZeroCostVecEnv` whose agents share one random global state per slot.

    As ``SwarmVecEnv``: ``obs["global"]`` is the swarm's state, identical for its U agents;
    ``obs["local"]`` stays different per agent.
    """

    def _obs(self) -> dict[str, np.ndarray]:
        obs = super()._obs()
        g = obs["global"]
        obs["global"] = np.broadcast_to(g[:1], g.shape).copy()
        return obs


def zero_cost_env(
    kind: str, observation_space: spaces.Dict, action_space: spaces.Space, num_envs: int, n: int
) -> ZeroCostVecEnv:
    """The ``kind`` (one of :data:`ZERO_COST_ENVS`) zero-cost env of ``n``-slot missions."""
    cls = {"slot-shared": SlotSharedZeroCostVecEnv, "independent": ZeroCostVecEnv}[kind]
    return cls(observation_space, action_space, num_envs, episode_length=n)  # type: ignore[arg-type]


class LearnerResult(NamedTuple):
    """Medians of the learner-only measurement [s per update] and MAPPO's epochs."""

    per_update: int
    mappo_s: dict[str, float]
    """Per zero-cost env kind."""
    mappo_epochs: dict[str, float]
    maskable_s: float


def measure_learner(
    algorithm: str,
    cfg: Config,
    env: VecEnv,
    num_bs: int,
    updates: int = 3,
    rounds: int = 3,
    kinds: tuple[str, ...] = ZERO_COST_ENVS,
) -> LearnerResult:
    """MAPPO/IPPO (``make_model``) on the zero-cost envs and MaskablePPO, alternating rounds.

    :param env: the SwarmVecEnv, for its spaces and U only (it is not stepped).
    """
    obs_space, act_space, num_envs = env.observation_space, env.action_space, env.num_envs
    n = cfg.scenario.mission.num_slots
    per_update = n * num_envs
    models: dict[str, Any] = {}
    for kind in kinds:
        venv = zero_cost_env(kind, obs_space, act_space, num_envs, n)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            models[kind] = make_model(algorithm, venv, cfg, num_bs, n, seed=0, device="cpu")
        time_learn(models[kind], per_update, updates=0)  # the warm-up update only
    times: dict[str, list[float]] = {kind: [] for kind in kinds}
    epochs: dict[str, list[float]] = {kind: [] for kind in kinds}
    maskable: list[float] = []
    for _ in range(rounds):
        for kind, model in models.items():
            before = model._n_updates  # MAPPO counts epochs
            times[kind] += list(time_learn(model, per_update, updates, warmup=0).seconds)
            epochs[kind].append((model._n_updates - before) / updates)
        zero = time_training(obs_space, act_space, num_envs, updates)  # type: ignore[arg-type]
        maskable += list(zero.seconds)
    return LearnerResult(
        per_update,
        {k: float(np.median(v)) for k, v in times.items()},
        {k: float(np.mean(v)) for k, v in epochs.items()},
        float(np.median(maskable)),
    )


def epoch_gflop(model: Any) -> float:
    """GFLOP of one epoch of ``model``'s PPO update: forward and backward of the policy on
    every mini-batch of its (full) rollout buffer, counted by torch's ``FlopCounterMode``
    (matrix products; the elementwise work is not counted). Training does ``n_epochs`` of
    them (MAPPO fewer where its KL stop ends the update)."""
    policy = model.policy
    with FlopCounterMode(display=False) as counter:
        for batch in model.rollout_buffer.get(model.batch_size):
            values, log_prob, entropy = policy.evaluate_actions(
                batch.observations, batch.actions, action_masks=batch.action_masks
            )
            loss = values.sum() + log_prob.sum() + (0.0 if entropy is None else entropy.sum())
            loss.backward()
    policy.zero_grad()
    return counter.get_total_flops() / 1e9


def report(name: str, res: LearnerResult) -> None:
    """Print throughputs and learner-only ratios (MAPPO / MaskablePPO agent-steps per second)."""
    thr_zero = res.per_update / res.maskable_s
    rows = [
        (f"{name} on {kind} zero-cost env:", s, f"({res.mappo_epochs[kind]:.1f} epochs)", True)
        for kind, s in res.mappo_s.items()
    ]
    rows.append(("MaskablePPO on zero-cost env:", res.maskable_s, "(10 epochs)", False))
    width = max(len(row[0]) for row in rows)
    print(f"learner only (zero-cost envs, {res.per_update} agent-steps per update):")
    for label, s, epochs, with_ratio in rows:
        thr = res.per_update / s
        ratio = f"  learner-only ratio {thr / thr_zero:.2f}" if with_ratio else ""
        print(f"  {label:{width}s} {s:6.2f} s/update {thr:8.1f} agent-steps/s {epochs}{ratio}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--algo", default="mappo-rbhr-csi")
    ap.add_argument("--profile", default="paper", choices=list(PROFILES))
    ap.add_argument("--updates", type=int, default=3, help="timed updates per model and round")
    ap.add_argument("--rounds", type=int, default=3, help="rounds alternating the models")
    ap.add_argument("--torch-threads", type=int, default=1)
    args = ap.parse_args()
    torch.set_num_threads(args.torch_threads)
    cfg = load_config(args.profile)
    variant = get_variant(args.algo)
    if variant.algorithm == "maddpg":
        ap.error("the learner-only comparison is for the PPO variants (MAPPO, IPPO)")
    # The env only for its spaces, U and B (it is not stepped).
    sc = build_scenario(cfg.scenario)
    ckm = load_or_build(sc, cfg.ckm, progress=False) if variant.options.csi == "ckm" else None
    vec = SwarmVecEnv(cfg, variant.env_options(cfg, true_metrics=False), scenario=sc, ckm=ckm)
    print(
        f"{args.algo}, {args.profile} profile: U={vec.num_envs}, B={sc.num_bs}, "
        f"obs {dict(vec.observation_space.spaces)}, actions {vec.action_space}; "
        f"torch threads {torch.get_num_threads()}, "
        f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')}"
    )
    report(
        args.algo,
        measure_learner(variant.algorithm, cfg, vec, sc.num_bs, args.updates, args.rounds),
    )


if __name__ == "__main__":
    main()
