"""Missions flown by a policy on the true channel, their seeds, and the evaluation files.

A *policy* is any callable ``policy(obs, masks) -> actions`` on :class:`~sagin.env.swarm.SwarmEnv`'s
arrays (``(U, 3)`` int actions); a stateful one (an optimizer such as the AO baselines) may also
have ``reset(seed)``. :func:`model_policy` adapts any model with SB3's
``predict(obs, action_masks=...)``, so this module needs no learner.

Mission seeds are split into disjoint blocks:

=======================  ==================================================================
block                    used by
=======================  ==================================================================
``VALIDATION_SEED ..``   model selection in ``train.py`` (:func:`validation_seeds`)
``DEV_SEED ..``          development: the command lines' default evaluation missions; every
                         screen, default and table chosen or shown while the project was
                         built was scored here
``TEST_SEED ..``         the sealed test block (``TEST_BLOCK`` missions): only the final
                         tables of a claim, asked for by name (``--missions test``)
``TRAIN_SEED ..``        training seed ``s`` flies its own block (:func:`training_seeds`)
=======================  ==================================================================

With ``mission.layout: random`` the layout is drawn from the mission seed, so the validation,
development and test layouts differ too.
"""

from __future__ import annotations

import csv
import json
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from sagin.config import Config, ConfigError, load_config_file
from sagin.env.actions import random_masked_actions
from sagin.env.swarm import SwarmEnv
from sagin.stats import mean_ci95

__all__ = [
    "ANOTHER_MODEL",
    "DEV_SEED",
    "MISSION_BLOCKS",
    "TEST_BLOCK",
    "TEST_SEED",
    "TRAIN_SEED",
    "TRAIN_SEED_STRIDE",
    "VALIDATION_SEED",
    "EvalResult",
    "Policy",
    "RunFiles",
    "RunFolderError",
    "model_policy",
    "random_policy",
    "read_run_meta",
    "resolve_run",
    "run_missions",
    "training_seeds",
    "validation_seeds",
    "write_results",
]

VALIDATION_SEED = 10_000
"""First mission seed of ``train.py``'s periodic evaluations (which pick ``best_model.zip``)."""
DEV_SEED = 20_000
"""First mission seed of the development missions, the default of every evaluation command:
apart from the training and model-selection missions, but designs and defaults were chosen on
them, so they are not a test set."""
TEST_SEED = 50_000
"""First mission seed of the sealed test block: no screen, default or figure was scored on
it; it is used only for the final tables of a claim (``python -m sagin.experiments ...
--missions test``)."""
TEST_BLOCK = 1_000
"""Missions in the sealed test block (``TEST_SEED .. TEST_SEED + TEST_BLOCK - 1``)."""
MISSION_BLOCKS = {"dev": DEV_SEED, "test": TEST_SEED}
"""First mission seed of each evaluation block, by the name ``--missions`` takes."""
TRAIN_SEED = 1_000_000
"""First mission seed of training seed 0; training seed ``s`` flies missions
``TRAIN_SEED + s * TRAIN_SEED_STRIDE + k``: a block of its own per seed."""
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
        missions would reach the development missions (``DEV_SEED ..``).
    """
    training_seeds(train_seed, missions)
    if VALIDATION_SEED + count > DEV_SEED:
        raise ConfigError(
            f"--eval-episodes: {count} model-selection missions from {VALIDATION_SEED} would "
            f"reach the development missions {DEV_SEED}+"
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


ANOTHER_MODEL = (
    "pass another of the run's model files instead (RUN/final_model.zip, RUN/checkpoints/*.zip) "
    "or restore this one"
)
"""What a command that evaluates a run's model tells a user whose model file does not load."""


class RunFolderError(ValueError):
    """A run folder, or one of its files, that is missing or does not load; the message names
    the path and what to do (a command prints it as its one line)."""


def read_run_meta(run_dir: str | Path) -> dict[str, Any]:
    """A run's ``run.json`` (the algorithm, seed and provenance ``train.py`` recorded).

    :raises RunFolderError: no such file, not JSON, or not an object with the run's ``algo``.
    """
    path = Path(run_dir) / "run.json"
    try:
        meta = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise RunFolderError(f"{path}: no such file (not a run folder of train.py)") from None
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        problem = f"not JSON ({exc})"
    except OSError as exc:
        problem = f"cannot be read ({exc.strerror or exc})"
    else:
        if isinstance(meta, dict) and isinstance(meta.get("algo"), str):
            return meta
        problem = "no object with the run's algo"
    raise RunFolderError(
        f"{path}: {problem}; restore the file (train.py writes it when the run starts)"
    )


def resolve_run(path: str | Path) -> RunFiles:
    """Find the config, variant and model of a run folder or of a model ``.zip`` in it.

    :raises RunFolderError: neither a run folder nor a model, or its ``config.yaml`` or
        ``run.json`` missing or not loading (naming the file).
    """
    p = Path(path)
    if p.is_dir():
        run_dir = p
        model = next(
            (run_dir / n for n in ("best_model.zip", "final_model.zip") if (run_dir / n).is_file()),
            None,
        )
        if model is None:
            # The newest complete checkpoint; temporary files of an interrupted save
            # (``*.tmp.zip``, sagin.atomic.save_atomic) are never models.
            ckpts = sorted(
                (f for f in (run_dir / "checkpoints").glob("*.zip") if not f.stem.endswith(".tmp")),
                key=lambda f: f.stat().st_mtime,
            )
            model = ckpts[-1] if ckpts else None
    elif p.is_file() and p.suffix == ".zip":
        model = p
        run_dir = p.parent.parent if p.parent.name == "checkpoints" else p.parent
    else:
        raise RunFolderError(f"{p}: neither a run folder nor a model .zip")
    cfg_file, meta_file = run_dir / "config.yaml", run_dir / "run.json"
    if not cfg_file.is_file() or not meta_file.is_file():
        raise RunFolderError(f"{run_dir}: no config.yaml/run.json (not a run folder of train.py)")
    variant = read_run_meta(run_dir)["algo"]
    try:
        config = load_config_file(cfg_file)
    except ConfigError as exc:  # it names the file
        raise RunFolderError(
            f"{exc}; restore it: it is the configuration the run was trained with"
        ) from None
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
