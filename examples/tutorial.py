"""A first session with sagin, end to end in a few minutes on a laptop (CI runs it).

    python examples/tutorial.py                  # quick profile, about 2 min on 2 cores
    python examples/tutorial.py --out my-tutorial --missions 100

1. Build the scenario of the paper's Sec. II and draw it (Fig. 1a: coverage map, best BS,
   the satellites' sky tracks).
2. Build the channel knowledge map by Kriging (Sec. III-A) and measure how well it predicts the
   true channel on held-out points.
3. Train MAPPO-RBHR-CKM, the proposed method, for a few missions with Table III's networks.
4. Evaluate it on the true channel against a random masked policy and Greedy-CKM, on missions
   it never trained on, and draw its trajectories (Fig. 1b).

Every step uses the package's public API; the files go to ``--out``.
"""

from __future__ import annotations

import argparse
import dataclasses
import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # as train.py: before numpy loads

from pathlib import Path

from policies.factory import make_model
from sagin.baselines.greedy import GreedyPolicy
from sagin.ckm.map import load_or_build
from sagin.ckm.report import evaluate_map
from sagin.config import load_config
from sagin.env.missions import TEST_SEED, model_policy, random_policy, run_missions
from sagin.env.swarm import SwarmEnv
from sagin.env.vec import SwarmVecEnv
from sagin.phy.scenario import build_scenario
from sagin.plots import render
from sagin.variants import get_variant


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="logs/tutorial", help="folder for the figures")
    ap.add_argument("--missions", type=int, default=20, help="training missions")
    ap.add_argument("--uavs", type=int, default=5)
    ap.add_argument("--eval-missions", type=int, default=3)
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    # 1. The scenario (quick profile: 5 UAVs, 16 fast-fading realizations per slot).
    cfg = load_config("quick", overrides=[f"scenario.uav.count={args.uavs}"])
    # A coarser map than the profile's keeps the tutorial short (the default is 12.5 m).
    cfg = dataclasses.replace(
        cfg, ckm=dataclasses.replace(cfg.ckm, spacing_m=25.0, cache_dir=str(out / "ckm"))
    )
    scenario = build_scenario(cfg.scenario)
    print(f"scenario: {scenario.num_uavs} UAVs, BSs {list(scenario.names)}")
    print(f"  {render.plot_scenario(scenario, out / 'scenario.png')}")

    # 2. The channel knowledge map, and its accuracy against the true channel.
    ckm = load_or_build(scenario, cfg.ckm, progress=False)
    nmse, gain_rmse_db, *_ = evaluate_map(scenario, ckm, num_points=100, num_trials=5)
    print(f"CKM: channel-gain RMSE {gain_rmse_db:.2f} dB on 100 held-out points")
    print("  NMSE [dB]: " + ", ".join(f"{k} {v:.1f}" for k, v in list(nmse.items())[:3]))

    # 3. MAPPO-RBHR-CKM: one sub-env per UAV, one shared policy, a centralized critic.
    variant = get_variant("mappo-rbhr-ckm")
    vec = SwarmVecEnv(cfg, variant.env_options(cfg, true_metrics=False), scenario=scenario, ckm=ckm)
    model = make_model(variant.algorithm, vec, cfg, seed=0, device="cpu")
    slots = cfg.scenario.mission.num_slots
    model.learn(args.missions * slots * scenario.num_uavs)
    print(f"trained {args.missions} missions ({model.num_timesteps} agent-steps)")

    # 4. Evaluation on the true channel, on test missions no method trained on.
    env = SwarmEnv(cfg, variant.env_options(cfg, true_metrics=True), scenario=scenario, ckm=ckm)
    seeds = list(range(TEST_SEED, TEST_SEED + args.eval_missions))
    for name, policy in (
        ("MAPPO-RBHR-CKM", model_policy(model)),
        ("random masked", random_policy(env.layout.nvec, seed=0)),
        ("Greedy-CKM", GreedyPolicy(env)),
    ):
        res = run_missions(env, policy, seeds)
        mean, half = res.mean_ci
        print(f"  {name:>15}: SEE {mean:9.0f} +- {half:.0f} bit/J over {len(seeds)} missions")
        if name == "MAPPO-RBHR-CKM":
            path = render.plot_trajectories(scenario, res.first_history, out / "trajectories.png")
            print(f"  {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
