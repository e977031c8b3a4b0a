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
import csv
import json
import math
import sys
import zipfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import yaml
from numpy.typing import NDArray
from scipy import stats

from sagin.config import Config, ConfigError, apply_overrides, from_dict, to_dict
from sagin.env.actions import random_masked_actions
from sagin.env.swarm import SwarmEnv

__all__ = [
    "EvalResult",
    "mean_ci95",
    "model_policy",
    "random_policy",
    "resolve_run",
    "run_missions",
    "training_seeds",
    "validation_seeds",
    "write_results",
]

VALIDATION_SEED = 10_000
"""First mission seed of ``train.py``'s periodic evaluations (which pick ``best_model.zip``)."""
TEST_SEED = 20_000
"""First mission seed of the final evaluations: distinct from the training missions and from
the model-selection missions, so a reported SEE is not biased by the choice of the model."""
TRAIN_SEED = 1_000_000
"""First mission seed of training seed 0; training seed ``s`` flies missions
``TRAIN_SEED + s * TRAIN_SEED_STRIDE + k``: a block of its own per seed (issue 13)."""
TRAIN_SEED_STRIDE = 1_000_000
"""Missions reserved for each training seed (more than any run trains on)."""


def training_seeds(train_seed: int, missions: int) -> range:
    """Mission seeds ``train.py`` trains seed ``train_seed`` on: its own block, disjoint from
    every other training seed's, from the validation missions and from the test missions.

    :raises ConfigError: a negative seed, or more missions than a seed's block holds.
    """
    if train_seed < 0:
        raise ConfigError(f"--seed: must be >= 0, got {train_seed}")
    if missions > TRAIN_SEED_STRIDE:
        raise ConfigError(
            f"train.episodes: {missions} missions exceed a seed's block of {TRAIN_SEED_STRIDE}"
        )
    first = TRAIN_SEED + train_seed * TRAIN_SEED_STRIDE
    return range(first, first + missions)


def validation_seeds(train_seed: int, missions: int, count: int) -> list[int]:
    """Seeds of ``train.py``'s model-selection missions: ``VALIDATION_SEED ..``, disjoint from
    every seed's training missions (:func:`training_seeds`) and from the test missions.

    :raises ConfigError: the training missions do not fit their block, or the selection
        missions would reach the test missions (``TEST_SEED ..``), which must stay unseen.
    """
    training_seeds(train_seed, missions)
    if VALIDATION_SEED + count > TEST_SEED:
        raise ConfigError(
            f"--eval-episodes: {count} model-selection missions from {VALIDATION_SEED} would "
            f"reach the evaluation missions {TEST_SEED}+"
        )
    return list(range(VALIDATION_SEED, VALIDATION_SEED + count))


Policy = Callable[[dict[str, NDArray[np.float32]], NDArray[np.bool_]], NDArray[np.int64]]


class EvalResult(NamedTuple):
    """Missions evaluated on the true channel."""

    seeds: list[int]
    see_bpj: NDArray[np.float64]
    """(K,) swarm SEE of each mission [bit/J]."""
    episodes: list[dict[str, Any]]
    """The SwarmEnv ``info["episode"]`` of each mission."""
    first_history: dict[str, NDArray[Any]]
    """History of the first mission (for plots)."""

    @property
    def mean_ci(self) -> tuple[float, float]:
        """(mean, half-width of the 95 % CI) of the SEE."""
        return mean_ci95(self.see_bpj)


def mean_ci95(x: Sequence[float] | NDArray[np.float64]) -> tuple[float, float]:
    """Mean and half-width of the Student-t 95 % confidence interval (0 for one sample)."""
    a = np.asarray(x, dtype=np.float64)
    if a.size < 2:
        return float(a.mean()), 0.0
    half = stats.t.ppf(0.975, a.size - 1) * a.std(ddof=1) / math.sqrt(a.size)
    return float(a.mean()), float(half)


def model_policy(model: Any, deterministic: bool = True) -> Policy:
    """A policy from an SB3 model with ``predict(obs, action_masks=...)``."""

    def act(obs: dict[str, NDArray[np.float32]], masks: NDArray[np.bool_]) -> NDArray[np.int64]:
        actions, _ = model.predict(obs, action_masks=masks, deterministic=deterministic)
        return np.asarray(actions, dtype=np.int64)

    return act


def random_policy(nvec: NDArray[np.int64], seed: int = 0) -> Policy:
    """Uniformly random among the allowed values of every action dimension."""
    rng = np.random.default_rng(seed)

    def act(obs: dict[str, NDArray[np.float32]], masks: NDArray[np.bool_]) -> NDArray[np.int64]:
        del obs
        return random_masked_actions(masks, nvec, rng)

    return act


def run_missions(env: SwarmEnv, policy: Policy, seeds: Sequence[int]) -> EvalResult:
    """Fly one mission per seed with ``policy``; metrics on the true channel.

    A policy with a ``reset(seed)`` method (a stateful optimizer such as the AO baselines) is
    told each mission's seed before its first slot.
    """
    if not env.options.true_metrics:
        raise ValueError("evaluation needs EnvOptions(true_metrics=True)")
    see, episodes, first = [], [], {}
    for k, seed in enumerate(seeds):
        obs, _ = env.reset(seed=int(seed))
        reset = getattr(policy, "reset", None)
        if callable(reset):
            reset(int(seed))
        while True:
            obs, _, _, truncated, info = env.step(policy(obs, env.action_masks()))
            if truncated:
                break
        episodes.append(info["episode"])
        see.append(info["episode"]["see_swarm_bpj"])
        if k == 0:
            first = env.history()
    return EvalResult(list(map(int, seeds)), np.array(see), episodes, first)


class RunFiles(NamedTuple):
    """What a run folder holds."""

    run_dir: Path
    model_path: Path | None
    config: Config
    variant: str


def resolve_run(path: str | Path) -> RunFiles:
    """Find the config, variant and model of a run folder or of a model ``.zip`` in it."""
    p = Path(path)
    if p.is_dir():
        run_dir = p
        model = next(
            (run_dir / n for n in ("best_model.zip", "final_model.zip") if (run_dir / n).is_file()),
            None,
        )
        if model is None:
            # The newest complete checkpoint; temporary files of an interrupted save
            # (``*.tmp.zip``, policies.callbacks.save_atomic) are never models.
            ckpts = sorted(
                (f for f in (run_dir / "checkpoints").glob("*.zip") if not f.stem.endswith(".tmp")),
                key=lambda f: f.stat().st_mtime,
            )
            model = ckpts[-1] if ckpts else None
    elif p.is_file() and p.suffix == ".zip":
        model = p
        run_dir = p.parent.parent if p.parent.name == "checkpoints" else p.parent
    else:
        raise FileNotFoundError(f"{p}: neither a run folder nor a model .zip")
    cfg_file, meta_file = run_dir / "config.yaml", run_dir / "run.json"
    if not cfg_file.is_file() or not meta_file.is_file():
        raise FileNotFoundError(
            f"{run_dir}: no config.yaml/run.json (not a run folder of train.py)"
        )
    config = from_dict(Config, yaml.safe_load(cfg_file.read_text()))
    variant = json.loads(meta_file.read_text())["algo"]
    return RunFiles(run_dir, model, config, variant)


def write_results(out_dir: Path, rows: list[tuple[str, EvalResult]]) -> None:
    """``evaluation.csv`` (one row per mission) and ``evaluation.md`` (mean and 95 % CI)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    with open(out_dir / "evaluation.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["policy", "seed", "see_bpj", "secrecy_bits", "energy_j", "arrival_error_m"])
        for name, res in rows:
            for seed, ep in zip(res.seeds, res.episodes, strict=True):
                w.writerow(
                    [
                        name,
                        seed,
                        ep["see_swarm_bpj"],
                        ep["secrecy_bits_total"],
                        ep["energy_j_total"],
                        ep["arrival_error_m"],
                    ]
                )
    lines = ["| policy | missions | SEE mean [bit/J] | 95 % CI |", "|---|---|---|---|"]
    for name, res in rows:
        m, h = res.mean_ci
        lines.append(f"| {name} | {len(res.seeds)} | {m:.1f} | ± {h:.1f} |")
    (out_dir / "evaluation.md").write_text("\n".join(lines) + "\n")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m sagin.evaluate", description=__doc__.splitlines()[0]
    )
    ap.add_argument("run", help="run folder of train.py, or a model .zip inside it")
    ap.add_argument("--episodes", type=int, default=5, help="missions (one per seed)")
    ap.add_argument(
        "--seed",
        type=int,
        default=TEST_SEED,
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
        print(f"error: --episodes: must be >= 1, got {args.episodes}", file=sys.stderr)
        return 2
    if args.seed < 0:
        print(f"error: --seed: must be >= 0 (a mission seed), got {args.seed}", file=sys.stderr)
        return 2
    try:
        run = resolve_run(args.run)
        if args.overrides:
            config = from_dict(Config, apply_overrides(to_dict(run.config), args.overrides))
            run = run._replace(config=config)
    except (FileNotFoundError, ConfigError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    from sagin.variants import get_variant

    variant = get_variant(run.variant)
    model = None
    if not args.random_only:
        if run.model_path is None:
            print(f"error: {run.run_dir} holds no model", file=sys.stderr)
            return 2
        from policies.factory import load_variant_model

        try:
            # Nothing in the file is unpickled (policies.factory.load_model).
            model = load_variant_model(run.variant, run.model_path, run.config, device="cpu")
        except (ValueError, KeyError, OSError, EOFError, zipfile.BadZipFile) as exc:
            # SB3 reports a truncated or foreign file as ValueError (not a zip) or KeyError
            # (a zip without SB3's entries).
            msg = " ".join(str(exc).split())
            print(f"error: {run.model_path}: not a loadable model ({msg})", file=sys.stderr)
            return 2
        print(f"model: {run.model_path}")
    env = SwarmEnv(run.config, variant.env_options(run.config, true_metrics=True))
    seeds = list(range(args.seed, args.seed + args.episodes))
    rows: list[tuple[str, EvalResult]] = []
    if model is not None:
        rows.append(
            (run.variant, run_missions(env, model_policy(model, not args.stochastic), seeds))
        )
    if args.random or args.random_only:
        rows.append(("random-masked", run_missions(env, random_policy(env.layout.nvec), seeds)))
    out = Path(args.out) if args.out else run.run_dir / "evaluation"
    write_results(out, rows)
    for name, res in rows:
        m, h = res.mean_ci
        print(f"{name:>24}: SEE {m:10.1f} ± {h:.1f} bit/J over {len(res.seeds)} missions (95 % CI)")
    if len(rows) == 2:
        print(f"ratio {rows[0][0]} / random = {rows[0][1].mean_ci[0] / rows[1][1].mean_ci[0]:.3f}")
    if not args.no_plots:
        from sagin.env import render

        for name, res in rows:
            render.plot_trajectories(
                env.scenario, res.first_history, out / f"trajectories_{name}.png"
            )
            ma = res.first_history["ma_positions_m"][:, 0]
            picks = np.linspace(0, len(ma) - 1, 4).round().astype(int)
            render.plot_ma_positions(
                env.scenario, ma[0], [ma[i] for i in picks], out / f"ma_{name}.png"
            )
    print(f"results in {out}/")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
