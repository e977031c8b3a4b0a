"""Per-slot upper bound of the link and MA decisions, with perfect CSI, along a trajectory.

    python -m sagin.baselines.bound --profile quick --episodes 10 --along greedy-ckm
    python -m sagin.baselines.bound --along logs/<run> --episodes 5 --out logs/<run>/bound
    python -m sagin.baselines.bound --summary results/bound   # the table of every bound.json

The command line of :mod:`sagin.baselines.bound`: it makes the reference policy (Greedy-CKM,
or a trained run's model flown deterministically, which is why it sits at the top layer) and
hands the library the policy as a callable.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from sagin import cli
from sagin.baselines.bound.missions import METHODS, resolve_method, run_bound, summary_table
from sagin.baselines.bound.slots import MAX_UAVS
from sagin.config import ConfigError, load_config
from sagin.env.missions import Policy
from sagin.env.swarm import SwarmEnv

__all__ = ["main"]


def _along(arg: str, profile: str | None, overrides: list[str]) -> tuple[SwarmEnv, Policy]:
    """The environment and policy whose missions are bounded (``--along``)."""
    from sagin.baselines.greedy import GREEDY_OPTIONS, GreedyPolicy

    if arg == "greedy-ckm":
        cfg = load_config(profile or "quick", None, overrides)
        env = SwarmEnv(cfg, GREEDY_OPTIONS)
        return env, GreedyPolicy(env)
    from sagin.env.missions import ANOTHER_MODEL, RunFolderError, model_policy, resolve_run
    from sagin.variants import get_variant

    if profile is not None or overrides:
        raise ConfigError("--profile/--set: a run given to --along brings its own config.yaml")
    try:
        run = resolve_run(arg)
    except RunFolderError as exc:
        raise ConfigError(f"--along: {exc}") from None
    if run.model_path is None:
        raise ConfigError(f"--along: {run.run_dir} holds no model")
    from policies.factory import ModelFileError, load_variant_model

    variant = get_variant(run.variant)
    try:
        model = load_variant_model(run.variant, run.model_path, run.config)
    except ModelFileError as exc:
        raise ConfigError(f"--along: {exc}; {ANOTHER_MODEL}") from None
    env = SwarmEnv(run.config, variant.env_options(run.config, true_metrics=True))
    return env, model_policy(model)


def main(argv: list[str] | None = None) -> int:
    """Bound the link and MA decisions along the missions a reference policy flies."""
    # a run of a plugin's variant can be given to --along
    if (refused := cli.load_plugins()) is not None:
        return refused
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    from sagin.env.missions import DEV_SEED

    ap = argparse.ArgumentParser(
        prog="python -m sagin.baselines.bound",
        description=__doc__.splitlines()[0],
        formatter_class=cli.HelpFormatter,
    )
    cli.add_config_arguments(
        ap, default_profile="quick", profile_help="with --along greedy-ckm", config=False
    )
    ap.add_argument("--episodes", type=int, default=5, help="missions (one per seed)")
    ap.add_argument("--eval-seed", type=int, default=DEV_SEED, help="first mission seed")
    ap.add_argument(
        "--along",
        default="greedy-ckm",
        metavar="greedy-ckm|RUN",
        help="the policy whose flown positions are bounded: Greedy-CKM, or a train.py run "
        "folder (or a model .zip in it) flown deterministically",
    )
    ap.add_argument(
        "--method",
        default="auto",
        choices=["auto", *METHODS],
        help=f"slot bound (auto: exhaustive for U <= {MAX_UAVS}, relaxed above)",
    )
    ap.add_argument(
        "--served-only",
        action="store_true",
        help="relaxed method: the local search keeps every UAV served (the learned methods' "
        "action space) instead of allowing none (problem P1)",
    )
    ap.add_argument("--out", default=None, help="write bound.json here")
    ap.add_argument(
        "--summary",
        metavar="ROOT",
        default=None,
        help="only print (and write to ROOT/summary.md) the table of every bound.json under ROOT",
    )
    args = ap.parse_args(argv)
    if args.summary is not None:
        root = Path(args.summary)
        if not root.is_dir():
            print(f"error: --summary: {root} is not a folder", file=sys.stderr)
            return 2
        table = summary_table(root)
        (root / "summary.md").write_text(table)
        print(table, end="")
        return 0
    try:
        if args.episodes < 1:
            raise ConfigError(f"--episodes: must be >= 1, got {args.episodes}")
        env, policy = _along(args.along, args.profile, cli.overrides_of(args))
        method = resolve_method(args.method, env.scenario.num_uavs)
    except ValueError as exc:  # ConfigError, or a method the swarm is too large for
        return cli.refuse(exc)
    seeds = list(range(args.eval_seed, args.eval_seed + args.episodes))
    run_bound(
        env, policy, seeds, method=method, served_only=args.served_only,
        out=Path(args.out) if args.out else None, along=args.along, profile=args.profile,
        overrides=cli.overrides_of(args),
    )  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
