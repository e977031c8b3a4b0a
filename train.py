"""Train the paper's default (MAPPO-RBHR-CKM) — one line: ``python train.py``.

Training lands with the MAPPO issue. Until then this entry point resolves the configuration
exactly as training will (profile, ``--config`` file, ``--set key=value``) and runs the
physical model end to end with the scripted mission of :mod:`sagin.scripted`, printing the
swarm's secrecy energy efficiency.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from sagin.config import ConfigError, load_config
from sagin.scenario import build_scenario
from sagin.scripted import run_scripted_mission


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description="Train MAPPO-RBHR-CKM (scripted mission for now)")
    ap.add_argument("--profile", default="paper", choices=["paper", "quick"])
    ap.add_argument("--config", default=None, help="YAML file overriding the profile")
    ap.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override one key, e.g. scenario.uav.count=10",
    )
    ap.add_argument("--seed", type=int, default=0, help="fast-fading seed")
    return ap.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        cfg = load_config(args.profile, args.config, args.overrides)
    except ConfigError as exc:
        print(f"invalid configuration: {exc}", file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    scenario = build_scenario(cfg.scenario)
    res = run_scripted_mission(scenario, seed=args.seed)
    shares = np.bincount(res.links.ravel() + 1, minlength=scenario.num_bs + 1) / res.links.size
    print(
        f"scenario {scenario.hash}: U={scenario.num_uavs}, N={cfg.scenario.mission.num_slots}, "
        f"N_ff={cfg.scenario.channel.num_realizations}"
    )
    print(
        "link shares: "
        + ", ".join(
            f"{name} {s:.2f}" for name, s in zip(("none", *scenario.names), shares, strict=True)
        )
    )
    print(
        f"mean secrecy rate {res.rate.mean():.3f} bit/s/Hz, propulsion {res.power_w.mean():.1f} W"
    )
    print(f"swarm SEE (P1) = {res.see_bpj:.1f} bit/J  [{time.perf_counter() - t0:.1f} s]")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
