"""``python -m sagin.baselines.ao VARIANT``: fly evaluation missions with one AO baseline.

    python -m sagin.baselines.ao ao-joint-csi --profile quick --episodes 5 --out logs/ao-joint
    python -m sagin.baselines.ao ao-straight-csi --profile quick --set ao.restarts=1

Writes the run folder: ``config.yaml``, ``run.json``, ``evaluation/`` (per-mission CSV, summary,
trajectory plot) and ``counters.json`` (CSI acquisitions, multiplications, time per slot).
"""

from __future__ import annotations

import argparse
import json
import time

import yaml

from sagin import cli
from sagin.baselines.ao.policy import AO_VARIANTS, evaluate_ao
from sagin.config import ConfigError, to_dict
from sagin.env.missions import DEV_SEED, write_results
from sagin.phy.scenario import build_scenario
from sagin.plots import render

__all__ = ["main"]


def main(argv: list[str] | None = None) -> int:
    """Fly evaluation missions with one AO variant and write the evaluation outputs."""
    import os

    if (refused := cli.load_plugins()) is not None:  # e.g. a plugin's channel model
        return refused

    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    ap = argparse.ArgumentParser(
        prog="python -m sagin.baselines.ao",
        description=__doc__.splitlines()[0].replace("``", ""),
        formatter_class=cli.HelpFormatter,
    )
    ap.add_argument("variant", choices=list(AO_VARIANTS))
    cli.add_config_arguments(ap)
    ap.add_argument("--seed", type=int, default=None, help="AO's own seed (ao.seed; default 0)")
    ap.add_argument("--episodes", type=int, default=5, help="missions (one per seed)")
    ap.add_argument("--eval-seed", type=int, default=DEV_SEED, help="first mission seed")
    ap.add_argument("--out", default=None, help="run folder (default logs/<variant>__...)")
    ap.add_argument("--no-plots", action="store_true")
    args = ap.parse_args(argv)
    try:
        seed_set = [f"ao.seed={args.seed}"] if args.seed is not None else []
        overrides = cli.overrides_of(args)
        if seed_set and any(o.split("=", 1)[0].strip() == "ao.seed" for o in overrides):
            raise ConfigError("ao.seed: given both by --seed and by --set; pass one")
        cfg = cli.config_from_args(args, seed_set)
        if args.episodes < 1:
            raise ConfigError(f"--episodes: must be >= 1, got {args.episodes}")
    except ConfigError as exc:
        return cli.refuse(exc)
    variant = AO_VARIANTS[args.variant]
    profile = cli.profile_of(args)
    out = cli.run_folder(args.out, "logs", args.variant, profile, f"s{cfg.ao.seed}")
    stamp = time.strftime("%Y%m%d-%H%M%S")
    (out / "config.yaml").write_text(yaml.safe_dump(to_dict(cfg), sort_keys=False))
    meta = {
        "algo": args.variant,
        "profile": profile,
        "seed": cfg.ao.seed,
        "overrides": overrides,
        "config_file": args.config,
        "created": stamp,
    }
    (out / "run.json").write_text(json.dumps(meta, indent=2))
    res, counters = evaluate_ao(cfg, variant, args.episodes, args.eval_seed, progress=True)
    write_results(out / "evaluation", [(args.variant, res)])
    summary = {
        **counters,
        "iterations": cfg.ao.iterations,
        "restarts": cfg.ao.restarts,
    }
    (out / "counters.json").write_text(json.dumps(summary, indent=2))
    m, h = res.mean_ci
    print(f"{args.variant}: SEE {m:.1f} ± {h:.1f} bit/J over {len(res.seeds)} missions (95 % CI)")
    print(
        f"per slot: {summary['inference_s_per_slot'] * 1e3:.0f} ms, "
        f"{summary['multiplications_per_slot']:.3g} multiplications; "
        f"{summary['acquisitions_per_mission']:.0f} CSI acquisitions per mission"
    )
    if not args.no_plots:
        sc = build_scenario(cfg.scenario)
        render.plot_trajectories(sc, res.first_history, out / "evaluation" / "trajectories.png")
    print(f"results in {out}/")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
