"""``python -m sagin.baselines.ao VARIANT``: fly evaluation missions with one AO baseline.

    python -m sagin.baselines.ao ao-joint-csi --profile quick --episodes 5 --out logs/ao-joint
    python -m sagin.baselines.ao ao-straight-csi --profile quick --set ao.restarts=1

Writes the run folder: ``config.yaml``, ``run.json``, ``evaluation/`` (per-mission CSV, summary,
trajectory plot) and ``counters.json`` (CSI acquisitions, multiplications, time per slot).
"""

from __future__ import annotations

import argparse

from sagin import cli
from sagin.baselines.ao.policy import AO_VARIANTS
from sagin.baselines.ao.run import ao_config, run_ao
from sagin.config import ConfigError
from sagin.env.missions import DEV_SEED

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
    profile, overrides = cli.profile_of(args), cli.overrides_of(args)
    try:
        cfg = ao_config(profile, args.config, overrides, args.seed)
        if args.episodes < 1:
            raise ConfigError(f"--episodes: must be >= 1, got {args.episodes}")
    except ConfigError as exc:
        return cli.refuse(exc)
    out = cli.run_folder(args.out, "logs", args.variant, profile, f"s{cfg.ao.seed}")
    res, _ = run_ao(
        cfg, args.variant, out, episodes=args.episodes, eval_seed=args.eval_seed,
        profile=profile, overrides=overrides, config_file=args.config,
    )  # fmt: skip
    if not args.no_plots:
        from sagin.phy.scenario import build_scenario
        from sagin.plots import render

        sc = build_scenario(cfg.scenario)
        render.plot_trajectories(sc, res.first_history, out / "evaluation" / "trajectories.png")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
