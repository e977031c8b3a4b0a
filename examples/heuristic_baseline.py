"""A new baseline on the environment's planning API, in a few lines.

    python -m examples.heuristic_baseline --episodes 3 --set scenario.uav.count=5

A baseline is a policy, any callable ``policy(obs, masks) -> actions`` on
:class:`~sagin.env.swarm.SwarmEnv`'s arrays (:mod:`sagin.env.missions`); besides the
observation it may read the planning API (``proposed_positions``, ``visible_links``,
``candidate_gains``, ``nominal_shift``, ``preview``, ...), as the AO baselines do. Then
:func:`~sagin.env.missions.run_missions` flies it on the true channel and scores it like every
other method. ``tests/test_planning_api.py`` checks that this one keeps every constraint and
beats a random masked policy.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from sagin.config import load_config
from sagin.env.missions import DEV_SEED, Policy, random_policy, run_missions
from sagin.env.swarm import EnvOptions, SwarmEnv


def goal_and_gain_heuristic(env: SwarmEnv) -> Policy:
    """Fly towards the goal; take the visible BS of the best nominal-array gain; keep the array
    at its nominal place. A complete baseline on the public planning API."""
    k, b = (int(n) for n in env.layout.nvec[:2])

    def act(obs: dict[str, NDArray[np.float32]], masks: NDArray[np.bool_]) -> NDArray[np.int64]:
        h_mask, l_mask = masks[:, :k], masks[:, k : k + b]
        toward_goal = (env.scenario.goals_m - env.positions) @ env.directions.T  # (U, K)
        heading = np.argmax(np.where(h_mask, toward_goal, -np.inf), axis=1)
        nxt = env.proposed_positions(heading)
        ok = l_mask & env.visible_links(nxt, env.slot + 1)
        gain = np.where(ok, env.candidate_gains[:, :, env.nominal_shift], -np.inf)
        link = np.where(ok.any(axis=1), np.argmax(gain, axis=1), np.argmax(l_mask, axis=1))
        shift = np.full_like(heading, env.nominal_shift)
        return np.stack([heading, link, shift], axis=1)

    return act


def main(argv: Sequence[str] | None = None) -> dict[str, float]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--profile", default="quick")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--episodes", type=int, default=3, help="missions (one per seed)")
    args = ap.parse_args(argv)
    env = SwarmEnv(load_config(args.profile, overrides=args.set), EnvOptions(csi="perfect"))
    seeds = list(range(DEV_SEED, DEV_SEED + args.episodes))
    scores = {}
    for name, policy in (
        ("goal-and-gain", goal_and_gain_heuristic(env)),
        ("random masked", random_policy(env.layout.nvec, seed=0)),
    ):
        mean, half = run_missions(env, policy, seeds).mean_ci
        print(f"{name:>15}: SEE {mean:9.0f} +- {half:.0f} bit/J over {len(seeds)} missions")
        scores[name] = mean
    return scores


if __name__ == "__main__":
    main()
