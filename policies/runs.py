"""A training run's folder: made new or reopened for a resume, with the checks that come first.

:func:`new_run` and :func:`resumed_run` write ``config.yaml`` (and its copy beside the
checkpoints, :data:`TRAINED_CONFIG`) and ``run.json``; :func:`policies.training.train` then
trains in the folder. Every check here runs before any folder is made or changed, so a refused
command leaves nothing behind.
"""

from __future__ import annotations

import errno
import json
from collections.abc import Sequence
from datetime import datetime
from pathlib import Path
from typing import Any, NamedTuple

import yaml

from sagin import cli
from sagin.config import (
    Config,
    ConfigError,
    TrainConfig,
    differing_keys,
    from_dict,
    load_config_file,
    to_dict,
)
from sagin.env.missions import read_run_meta
from sagin.provenance import provenance
from sagin.variants import get_variant

__all__ = [
    "RESUME_MAY_CHANGE",
    "TRAINED_CONFIG",
    "RunFolder",
    "check_device",
    "check_trained_config",
    "check_updates",
    "is_disk_full",
    "new_run",
    "resumed_run",
    "write_config",
    "write_failed_message",
]

TRAINED_CONFIG = Path("checkpoints") / "config.yaml"
"""The resolved configuration the run's checkpoints are trained with, written beside them when
training starts: a resume refuses a ``config.yaml`` that differs from it (a checkpoint
continued under another configuration is not a continuation)."""
RESUME_MAY_CHANGE = ("train.episodes",)
"""The keys a resume may change: ``--episodes`` extends the budget."""

write_atomic = cli.write_text_atomic


class RunFolder(NamedTuple):
    """A run folder ready to train in."""

    run_dir: Path
    config: Config
    """The resolved configuration (``config.yaml``)."""
    meta: dict[str, Any]
    """``run.json``: the algorithm, seed, provenance, resumes."""


def check_updates(algo: str, cfg: Config) -> None:
    """PPO trains in whole updates of ``train.episodes_per_update`` missions: refuse a budget
    that is not a multiple (SB3 would silently fly the rest of the last update)."""
    tr = cfg.train
    if get_variant(algo).algorithm != "maddpg" and tr.episodes % tr.episodes_per_update:
        raise ConfigError(
            f"train.episodes: {tr.episodes} missions are not whole PPO updates of "
            f"train.episodes_per_update = {tr.episodes_per_update} missions"
        )
    # Options of the PPO actor that MADDPG's actor does not have: refuse, never ignore.
    if get_variant(algo).algorithm == "maddpg":
        for key in ("link_head", "actor_input"):
            default = getattr(TrainConfig(), key)  # the paper's actor, which MADDPG's matches
            if getattr(tr, key) != default:
                raise ConfigError(
                    f"train.{key}: {getattr(tr, key)!r} is an option of the MAPPO/IPPO actor; "
                    f"{algo} has none (leave it at {default!r})"
                )


def check_device(device: str) -> None:
    """Refuse a torch device that does not parse or is not on this machine (before any
    folder): ``--device cuda`` without CUDA used to train on the CPU silently."""
    if device == "auto":
        return
    import torch

    try:
        dev = torch.device(device)
    except (RuntimeError, ValueError):
        raise ConfigError(f"--device: not a torch device: {device!r}") from None
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise ConfigError(f"--device {device}: CUDA is not available on this machine")
    if dev.type == "cuda" and dev.index is not None and dev.index >= torch.cuda.device_count():
        raise ConfigError(f"--device {device}: this machine has {torch.cuda.device_count()} GPUs")
    if dev.type not in ("cpu", "cuda"):
        raise ConfigError(f"--device {device}: only cpu and cuda are supported")


def new_run(
    cfg: Config,
    algo: str,
    profile: str,
    seed: int,
    logdir: str | Path,
    *,
    eval_episodes: int,
    overrides: Sequence[str] = (),
    config_file: str | None = None,
) -> RunFolder:
    """Make ``logdir/<algo>__<profile>__s<seed>__<time>/`` with its ``config.yaml`` and
    ``run.json``, after checking the budget and the missions (:func:`check_updates`).

    :param overrides: the ``--set`` overrides the configuration came from (for ``run.json``).
    :param config_file: the ``--config`` file it came from (for ``run.json``).
    :raises ConfigError: a budget or mission count that cannot train (no folder is made).
    """
    from sagin.env.missions import training_seeds, validation_seeds

    check_updates(algo, cfg)  # before any folder
    if cfg.ckm.perfect:
        raise ConfigError(
            "ckm.perfect: a map without error is for evaluations (python -m sagin.evaluate); "
            "a policy trained on the true channel is a CSI arm, whose acquisitions are counted"
        )
    validation_seeds(seed, cfg.train.episodes, eval_episodes)
    run_dir = cli.run_folder(None, logdir, algo, profile, f"s{seed}")
    missions = training_seeds(seed, cfg.train.episodes)
    meta = {
        "algo": algo,
        "profile": profile,
        "seed": seed,
        "training_missions": [missions[0], missions[-1]],
        "overrides": list(overrides),
        "config_file": config_file,
        "created": run_dir.name.rsplit("__", 1)[1],
        "provenance": provenance(),
    }
    write_config(run_dir, cfg)
    write_atomic(run_dir / "run.json", json.dumps(meta, indent=2))
    return RunFolder(run_dir, cfg, meta)


def write_config(run_dir: Path, cfg: Config) -> None:
    """``config.yaml`` and its copy beside the checkpoints (:data:`TRAINED_CONFIG`)."""
    text = yaml.safe_dump(to_dict(cfg), sort_keys=False)
    write_atomic(run_dir / "config.yaml", text)
    write_atomic(run_dir / TRAINED_CONFIG, text)


def check_trained_config(run_dir: Path, cfg: Config) -> None:
    """Refuse to resume under a ``config.yaml`` that is not the configuration the run's
    checkpoint was trained with (:data:`TRAINED_CONFIG`), naming the first key that differs.

    A run from before this check has no copy: its ``config.yaml`` is taken as the one, with a
    note (the resume then writes the copy).
    """
    trained_file = run_dir / TRAINED_CONFIG
    if not trained_file.is_file():
        print(
            f"note: no {trained_file} (a run from before resumes were checked): taking "
            f"{run_dir / 'config.yaml'} as the configuration its checkpoint was trained with"
        )
        return
    trained = load_config_file(trained_file)
    changed = [
        d for d in differing_keys(to_dict(trained), to_dict(cfg)) if d[0] not in RESUME_MAY_CHANGE
    ]
    if changed:
        key, was, now = changed[0]
        more = f" (and {len(changed) - 1} more keys)" if len(changed) > 1 else ""
        raise ConfigError(
            f"{run_dir / 'config.yaml'}: {key} is {now!r}, but the run's checkpoint was trained "
            f"with {was!r} ({trained_file}){more}; --resume continues a run under its own "
            f"configuration only: put {key} back to {was!r}, or train a new run with the "
            f"change (--set {key}=...)"
        )


def resumed_run(
    run_dir: str | Path, *, eval_episodes: int, episodes: int | None = None
) -> RunFolder:
    """Reopen ``run_dir`` to continue it under its own configuration; ``episodes`` extends
    the budget. Records the resume in ``run.json`` and the budget in ``config.yaml``.

    :raises ConfigError: no such folder, or a ``config.yaml`` other than the checkpoint's.
    :raises RunFolderError: a ``run.json`` that is not one.
    """
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise ConfigError(f"--resume {run_dir}: no such run folder")
    meta = read_run_meta(run_dir)
    cfg = load_config_file(run_dir / "config.yaml")
    check_trained_config(run_dir, cfg)
    if episodes is not None:
        cfg = from_dict(
            Config, {**to_dict(cfg), "train": {**to_dict(cfg.train), "episodes": episodes}}
        )
    from sagin.env.missions import validation_seeds

    check_updates(meta["algo"], cfg)
    validation_seeds(int(meta["seed"]), cfg.train.episodes, eval_episodes)
    # The run's files say what it became: config.yaml holds the extended budget, run.json
    # each resume with its code version.
    resume = {
        "at": datetime.now().strftime("%Y%m%d-%H%M%S"),
        "episodes": cfg.train.episodes,
        "provenance": provenance(),
    }
    meta.setdefault("resumes", []).append(resume)
    write_config(run_dir, cfg)
    write_atomic(run_dir / "run.json", json.dumps(meta, indent=2))
    return RunFolder(run_dir, cfg, meta)


def is_disk_full(exc: OSError) -> bool:
    """Whether ``exc`` is a file that could not be written (a full disk or quota)."""
    from sagin.atomic import WriteError

    return isinstance(exc, WriteError) or exc.errno in (errno.ENOSPC, errno.EDQUOT)


def write_failed_message(exc: OSError, run_dir: Path | None) -> str:
    """One line for a file that could not be written (a full disk): which file, why, and how
    to go on. Every file a later step reads is written atomically (:mod:`sagin.atomic`), so
    those written before are intact and the last checkpoint resumes."""
    what = exc.filename or (f"a file under {run_dir}" if run_dir else "a file")
    resumable = run_dir is not None and (run_dir / "checkpoints" / "latest.zip").is_file()
    then = (
        f"free space, then continue with: python train.py --resume {run_dir}"
        if resumable
        else "free space, then run the command again"
    )
    return (
        f"error: cannot write {what}: {exc.strerror or exc}; the files written before it are "
        f"intact: {then}"
    )
