"""Full training and environment throughput against U and N_ff (the scaling table).

For each swarm size U (at the paper's N_ff) and each number of fast-fading realizations N_ff
(at the paper's U = 20), measures in one run, on the paper profile otherwise:

* the environment alone: agent-steps per second of ``SwarmEnv.step`` with random masked
  actions (perfect CSI with the true-channel metrics, as the CSI variants train);
* full training: agent-steps per second of ``MAPPO.learn`` as ``train.py`` builds it
  (``make_model``, Table III, one mission per update; MAPPO-RBHR-CSI by default);
* sb3-contrib ``MaskablePPO.learn`` on the zero-cost env with the same spaces (its cost does not
  depend on N_ff), alternated with the full training one update at a time, and their ratio.

MaskablePPO's networks take the whole global state (U x D_x + B wide), MAPPO's critic one agent
state at a time, so the ratio grows with U. Prints a markdown table (for docs/PERFORMANCE.md).

    python benchmarks/bench_scaling.py [--algo mappo-rbhr-csi] [--updates 2] [--steps 10]
                                       [--uavs 5 10 20 50 100] [--realizations 16 50 100 200]
"""

from __future__ import annotations

import os
import sys

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # as train.py does

import argparse
import warnings
from pathlib import Path

import numpy as np
import torch
from summary import emit  # benchmarks/summary.py (the script's folder)

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_env import (
    SCALING_REALIZATIONS,
    SCALING_UAVS,
    _config,
    time_env,
    time_learn,
    zero_cost_maskable_ppo,
)

from policies.factory import make_model
from sagin.env import SwarmEnv
from sagin.env.vec import SwarmVecEnv
from sagin.phy.scenario import build_scenario
from sagin.variants import get_variant


def measure_point(
    algo: str, uavs: int, realizations: int, updates: int, steps: int
) -> dict[str, float]:
    """Env, full-training and MaskablePPO throughputs [agent-steps/s] at one (U, N_ff)."""
    variant = get_variant(algo)
    if variant.options.csi == "ckm":
        raise SystemExit(f"--algo {algo}: a CKM variant needs a map per U; use a CSI variant")
    cfg = _config(uavs, realizations, False)
    sc = build_scenario(cfg.scenario)
    options = variant.env_options(cfg, true_metrics=True)
    env_t = time_env(SwarmEnv(cfg, options, scenario=sc), steps)
    vec = SwarmVecEnv(cfg, options, scenario=sc)
    n = cfg.scenario.mission.num_slots
    per_update = n * uavs
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # the last mini-batch may be short
        model = make_model(variant.algorithm, vec, cfg, sc.num_bs, n, seed=0, device="cpu")
        zero, _ = zero_cost_maskable_ppo(vec.observation_space, vec.action_space, uavs)
        model.learn(per_update)
        zero.learn(per_update)
    full_s, zero_s = [], []
    for _ in range(updates):  # alternating, so a burst of other work slows both
        full_s.append(time_learn(model, per_update, 1, warmup=0).median_s)
        zero_s.append(time_learn(zero, per_update, 1, warmup=0).median_s)
    return {
        "uavs": uavs,
        "realizations": realizations,
        "env_agent_steps_per_s": uavs / env_t.median_s,
        "train_agent_steps_per_s": per_update / float(np.median(full_s)),
        "maskable_ppo_agent_steps_per_s": per_update / float(np.median(zero_s)),
        "ratio": float(np.median(np.asarray(zero_s) / np.asarray(full_s))),
        "s_per_mission": float(np.median(full_s)),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--algo", default="mappo-rbhr-csi")
    ap.add_argument("--updates", type=int, default=2, help="timed updates per point")
    ap.add_argument("--steps", type=int, default=10, help="timed env steps per point")
    ap.add_argument("--uavs", type=int, nargs="+", default=list(SCALING_UAVS))
    ap.add_argument("--realizations", type=int, nargs="+", default=list(SCALING_REALIZATIONS))
    ap.add_argument("--torch-threads", type=int, default=1)
    args = ap.parse_args()
    for name in ("updates", "steps", "torch_threads"):
        if getattr(args, name) < 1:
            ap.error(f"--{name.replace('_', '-')} must be >= 1")
    if min(args.uavs) < 1 or min(args.realizations) < 1:
        ap.error("--uavs and --realizations must be >= 1")
    torch.set_num_threads(args.torch_threads)
    paper_u, paper_nff = 20, 100
    points = [(u, paper_nff) for u in args.uavs]
    points += [(paper_u, r) for r in args.realizations if (paper_u, r) not in points]
    print(
        f"{args.algo}, paper profile; torch threads {torch.get_num_threads()}, "
        f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')}, load average "
        f"{os.getloadavg()[0]:.1f} at start; {args.updates} alternating updates and "
        f"{args.steps} env steps per point"
    )
    print(
        "\n| U | N_ff | env agent-steps/s | training agent-steps/s | s per mission | "
        "MaskablePPO (zero-cost env) agent-steps/s | ratio |"
    )
    print("|---|---|---|---|---|---|---|")
    figures: dict[str, float] = {}
    for u, r in points:
        row = measure_point(args.algo, u, r, args.updates, args.steps)
        print(
            f"| {u} | {r} | {row['env_agent_steps_per_s']:.0f} | "
            f"{row['train_agent_steps_per_s']:.0f} | {row['s_per_mission']:.2f} | "
            f"{row['maskable_ppo_agent_steps_per_s']:.0f} | {row['ratio']:.2f} |",
            flush=True,
        )
        figures[f"train_u{u}_nff{r}"] = row["train_agent_steps_per_s"]
        figures[f"env_u{u}_nff{r}"] = row["env_agent_steps_per_s"]
        figures[f"ratio_u{u}_nff{r}"] = row["ratio"]
    emit("bench_scaling", algo=args.algo, **figures)
    print(f"\nload average {os.getloadavg()[0]:.1f} at the end (other processes skew timings)")


if __name__ == "__main__":
    main()
