"""MPE's simple_spread (mpe2) trained by the project's MAPPO through ParallelEnvVec.

    pip install -c constraints-cpu.txt -e ".[mpe]"
    python -m examples.train_mpe                 # ~1.5e5 env steps, a few minutes on one core
    python -m examples.train_mpe --tiny          # a smoke run of a few seconds (CI)

``simple_spread_v3`` with N = 3 agents and landmarks, discrete actions, 25 cycles: every
agent is a sub-environment of one :class:`~policies.wrappers.ParallelEnvVec` (``--copies``
copies of the env side by side), one shared actor on the agent's 18 observations, and the
centralized critic on the env's ``state()`` (54 entries) with the agent's own observation.
Nothing here is specific to MPE but the env constructor: any homogeneous PettingZoo
``ParallelEnv`` with Discrete or MultiDiscrete actions trains the same way.

The printed mean return is an agent's return over an episode (25 steps; with the default
``local_ratio=0.5``, half the team's landmark-coverage reward and half its own collision
penalty), averaged over agents and over the episodes of the last tenth of training.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from policies import IPPO, MAPPO
from policies.wrappers import ParallelEnvVec

EPISODE_STEPS = 25
"""simple_spread's ``max_cycles``: env steps per episode."""


@dataclass(frozen=True)
class SpreadRun:
    """One training run's settings; frames are env steps of the whole team, as BenchMARL
    counts them (SB3's ``total_timesteps`` is ``frames * N``, one per agent)."""

    frames: int = 150_000
    """Env steps of training."""
    copies: int = 8
    """Copies of the env stepped side by side (``num_envs = copies * N``)."""
    frames_per_batch: int = 4_000
    """Env steps per PPO update (``n_steps = frames_per_batch / copies`` per sub-env)."""
    minibatches: int = 4
    """Minibatches per epoch."""
    n_epochs: int = 10
    """Passes over the rollout per update."""
    learning_rate: float = 7e-4
    """Adam's step size."""
    gamma: float = 0.99
    """Discount."""
    gae_lambda: float = 0.95
    """GAE's lambda."""
    ent_coef: float = 0.01
    """Entropy bonus."""
    hidden: tuple[int, ...] = (64, 64)
    """Actor and critic MLP widths (Tanh)."""
    num_agents: int = 3
    """N, agents and landmarks."""
    algo: str = "mappo"
    """``mappo`` (centralized critic on ``state()``) or ``ippo`` (critic on the local obs)."""
    seed: int = 0
    """Seed of the model and of the envs (copy ``c`` starts from ``seed + c``)."""


def make_env(num_agents: int = 3) -> Any:
    """One ``simple_spread_v3`` ParallelEnv: N agents, discrete actions, 25 cycles."""
    from mpe2 import simple_spread_v3  # the optional [mpe] extra

    return simple_spread_v3.parallel_env(
        N=num_agents, max_cycles=EPISODE_STEPS, continuous_actions=False
    )


def build_model(run: SpreadRun, device: str = "cpu") -> MAPPO:
    """The MAPPO (or IPPO) model of ``run`` on a fresh ParallelEnvVec of simple_spread."""
    vec = ParallelEnvVec([make_env(run.num_agents) for _ in range(run.copies)])
    n_steps = max(1, run.frames_per_batch // run.copies)
    batch = n_steps * vec.num_envs
    hidden = list(run.hidden)
    policy_kwargs: dict[str, Any] = {
        "net_arch": {"pi": hidden, "vf": hidden},
        "activation_fn": torch.nn.Tanh,
    }
    if run.algo == "mappo":
        # The critic's MLP reads [state, own observation] directly, as wide as the actor's.
        policy_kwargs["critic_extractor_kwargs"] = {"encoder_dims": ()}
    elif run.algo != "ippo":
        raise ValueError(f"algo={run.algo!r}: expected 'mappo' or 'ippo'")
    cls = MAPPO if run.algo == "mappo" else IPPO
    return cls(
        "MultiInputPolicy",
        vec,
        n_steps=n_steps,
        batch_size=max(1, batch // run.minibatches),
        n_epochs=run.n_epochs,
        learning_rate=run.learning_rate,
        gamma=run.gamma,
        gae_lambda=run.gae_lambda,
        ent_coef=run.ent_coef,
        policy_kwargs=policy_kwargs,
        seed=run.seed,
        device=device,
    )


def train(run: SpreadRun, device: str = "cpu") -> dict[str, float]:
    """Train ``run``; returns ``mean_return`` (the last tenth of training's episodes),
    ``frames`` and ``wall_s``."""
    start = time.perf_counter()
    model = build_model(run, device)
    returns: list[tuple[int, float]] = []  # (frame at the episode's end, agent return)
    n = run.num_agents

    def record(locals_: dict[str, Any], _: Any) -> bool:
        for info in locals_["infos"]:
            if "episode" in info:
                returns.append((model.num_timesteps // n, float(info["episode"]["r"])))
        return True

    model.learn(run.frames * n, callback=record)
    wall = time.perf_counter() - start
    frames = model.num_timesteps // n
    last = [r for f, r in returns if f > 0.9 * frames] or [r for _, r in returns]
    return {"mean_return": float(np.mean(last)), "frames": float(frames), "wall_s": wall}


def main(argv: Sequence[str] | None = None) -> dict[str, float]:
    """Parse the arguments, train, print and return :func:`train`'s result."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=SpreadRun.frames, help="env steps")
    ap.add_argument("--tiny", action="store_true", help="a smoke budget: 2 updates")
    ap.add_argument("--algo", choices=["mappo", "ippo"], default="mappo")
    ap.add_argument("--copies", type=int, default=SpreadRun.copies)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--torch-threads", type=int, default=1)
    args = ap.parse_args(argv)
    torch.set_num_threads(args.torch_threads)
    run = SpreadRun(frames=args.frames, copies=args.copies, algo=args.algo, seed=args.seed)
    if args.tiny:
        run = SpreadRun(frames=400, copies=2, frames_per_batch=200, n_epochs=2,
                        algo=args.algo, seed=args.seed)  # fmt: skip
    result = train(run)
    print(
        f"simple_spread_v3 {run.algo}: mean return {result['mean_return']:.2f} over the last "
        f"tenth of {result['frames']:.0f} env steps ({result['wall_s']:.1f} s)"
    )
    return result


if __name__ == "__main__":
    main()
