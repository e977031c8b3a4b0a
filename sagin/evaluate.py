"""Evaluate a trained run (or a random masked policy) on the true channel.

    python -m sagin.evaluate logs/<run>               # the run's best (else final) model
    python -m sagin.evaluate logs/<run>/final_model.zip --episodes 10
    python -m sagin.evaluate logs/<run> --random      # random masked policy, same seeds

Runs deterministic missions on seeds ``seed, seed+1, ...`` (default 20000+: distinct from
the training missions and from the 10000+ missions ``train.py`` selects its best model on),
reports the swarm SEE (P1) mean and 95 % confidence interval (Student t over missions), writes
``evaluation.csv``/``evaluation.md`` and, for the first mission, the trajectory and MA plots.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from policies.factory import ModelFileError, load_variant_model
from sagin import cli
from sagin.atomic import write_json_atomic
from sagin.ckm.refresh import RefreshedCKMCSI
from sagin.config import Config, ConfigError, apply_overrides, from_dict, to_dict
from sagin.env.missions import (
    ANOTHER_MODEL,
    DEV_SEED,
    EvalResult,
    RunFiles,
    RunFolderError,
    model_policy,
    random_policy,
    resolve_run,
    run_missions,
    write_results,
)
from sagin.env.swarm import SwarmEnv
from sagin.names import display_name
from sagin.plots import render
from sagin.variants import get_variant

__all__ = ["EvaluationError", "evaluate_run", "main"]


class EvaluationError(ValueError):
    """A run or model that cannot be evaluated (the message names it and why)."""


def evaluate_run(
    run_or_model: str | Path,
    *,
    episodes: int = 5,
    seed: int = DEV_SEED,
    out: str | Path | None = None,
    plots: bool = True,
    random: bool = False,
    random_only: bool = False,
    stochastic: bool = False,
    overrides: Sequence[str] = (),
) -> list[tuple[str, EvalResult]]:
    """Fly missions ``seed .. seed + episodes - 1`` with a run's model on the true channel and
    write ``evaluation.csv`` / ``evaluation.md`` (and the first mission's plots) to ``out``.

    :param run_or_model: a run folder of ``train.py`` (its best, else final model) or a model
        ``.zip`` inside one.
    :param out: the output folder (default ``RUN/evaluation``).
    :param random: also a random masked policy on the same missions; ``random_only``: only it.
    :param stochastic: sample the actions instead of taking the mode.
    :param overrides: ``key=value`` changes of the run's configuration.
    :returns: ``(policy name, result)`` per policy evaluated.
    :raises EvaluationError: not a run, no model, or a model file that does not load.
    """
    try:
        run = resolve_run(run_or_model)
        if overrides:
            config = from_dict(Config, apply_overrides(to_dict(run.config), list(overrides)))
            run = run._replace(config=config)
    except (RunFolderError, ConfigError) as exc:
        raise EvaluationError(str(exc)) from None
    variant = get_variant(run.variant)
    model = None if random_only else _load_model(run)
    env = SwarmEnv(run.config, variant.env_options(run.config, true_metrics=True))
    seeds = list(range(seed, seed + episodes))
    rows: list[tuple[str, EvalResult]] = []
    if model is not None:
        rows.append((run.variant, run_missions(env, model_policy(model, not stochastic), seeds)))
    if random or random_only:
        rows.append(("random-masked", run_missions(env, random_policy(env.layout.nvec), seeds)))
    folder = Path(out) if out else run.run_dir / "evaluation"
    write_results(folder, rows)
    if model is not None and isinstance(env.csi, RefreshedCKMCSI):
        # the map's online refresh acquires CSI: its count per mission beside the SEE
        flown = rows[0][1].episodes
        write_json_atomic(folder / "refresh.json", {
            "acquisitions_per_mission": [int(ep["csi_acquisitions"]) for ep in flown],
            "samples_per_slot": run.config.ckm.refresh.samples_per_slot,
            "refresh": to_dict(run.config.ckm.refresh),  # every setting it flew with
        })  # fmt: skip
    for name, res in rows:
        m, h = res.mean_ci
        print(f"{name:>24}: SEE {m:10.1f} ± {h:.1f} bit/J over {len(res.seeds)} missions (95 % CI)")
    if len(rows) == 2:
        print(f"ratio {rows[0][0]} / random = {rows[0][1].mean_ci[0] / rows[1][1].mean_ci[0]:.3f}")
    if plots:
        _plot(env, rows, folder)
    print(f"results in {folder}/")
    return rows


def _load_model(run: RunFiles) -> Any:
    """The run's model, loaded without unpickling anything (:func:`policies.factory.load_model`)."""
    if run.model_path is None:
        raise EvaluationError(f"{run.run_dir} holds no model")
    try:
        model = load_variant_model(run.variant, run.model_path, run.config, device="cpu")
    except ModelFileError as exc:
        raise EvaluationError(f"{exc}; {ANOTHER_MODEL}") from None
    print(f"model: {run.model_path}")
    return model


def _plot(env: SwarmEnv, rows: list[tuple[str, EvalResult]], out: Path) -> None:
    """Each policy's first mission: the trajectories and UAV 0's array at four slots."""
    for name, res in rows:
        u, n = env.scenario.num_uavs, env.num_slots
        render.plot_trajectories(
            env.scenario,
            res.first_history,
            out / f"trajectories_{name}.png",
            title=f"{display_name(name)}: mission {res.seeds[0]}, {u} UAVs, {n} slots",
        )
        # UAV 0 at four slots spread over the mission, against its nominal array.
        ma = res.first_history["ma_positions_m"][:, 0]
        picks = np.unique(np.linspace(1, len(ma) - 1, 4).round().astype(int))
        render.plot_ma_positions(
            env.scenario,
            env.scenario.ma_nominal_m,
            [ma[i] for i in picks],
            out / f"ma_{name}.png",
            labels=[f"slot {i}" for i in picks],
            uav=0,
        )


def main(argv: list[str] | None = None) -> int:
    # extensions named by SAGIN_PLUGINS / entry points
    if (refused := cli.load_plugins()) is not None:
        return refused
    ap = argparse.ArgumentParser(
        prog="python -m sagin.evaluate",
        description=__doc__.splitlines()[0],
        formatter_class=cli.HelpFormatter,
    )
    ap.add_argument("run", help="run folder of train.py, or a model .zip inside it")
    ap.add_argument("--episodes", type=int, default=5, help="missions (one per seed)")
    ap.add_argument(
        "--seed",
        type=int,
        default=DEV_SEED,
        help="first evaluation seed (default: past train.py's model-selection missions)",
    )
    ap.add_argument("--random", action="store_true", help="also evaluate a random masked policy")
    ap.add_argument("--random-only", action="store_true", help="only the random masked policy")
    ap.add_argument("--stochastic", action="store_true", help="sample instead of the mode")
    ap.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="evaluate under a changed configuration, e.g. scenario.channel.num_realizations=100 "
        "(keys that change the observation or action spaces make the model refuse to load)",
    )
    ap.add_argument("--out", default=None, help="output folder (default: RUN/evaluation)")
    ap.add_argument("--no-plots", action="store_true")
    args = ap.parse_args(argv)
    if args.episodes < 1:
        return cli.refuse(f"--episodes: must be >= 1, got {args.episodes}", "error")
    if args.seed < 0:
        return cli.refuse(f"--seed: must be >= 0 (a mission seed), got {args.seed}", "error")
    try:
        evaluate_run(
            args.run, episodes=args.episodes, seed=args.seed, out=args.out,
            plots=not args.no_plots, random=args.random, random_only=args.random_only,
            stochastic=args.stochastic, overrides=args.overrides,
        )  # fmt: skip
    except EvaluationError as exc:
        return cli.refuse(exc, "error")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
