"""Train the swarm: ``python train.py`` trains the paper's MAPPO-RBHR-CKM on the paper profile.

    python train.py                                   # MAPPO-RBHR-CKM, 20 UAVs, Table III
    python train.py --profile quick                   # 5 UAVs, a few minutes on 2 cores
    python train.py --algo mappo-rbhr-csi --seed 3 --episodes 500
    python train.py --set scenario.uav.count=10 --set train.learning_rate=3e-4
    python train.py --resume logs/<run>               # continue a run where it stopped

Each run writes ``logs/<algo>__<profile>__s<seed>__<time>/``: ``config.yaml`` (the resolved
configuration), ``run.json``, TensorBoard events in ``tb/`` (``tensorboard --logdir logs``),
``checkpoints/`` (SB3 CheckpointCallback every ``--checkpoint-every`` missions, and
``latest.zip`` for ``--resume``: at every PPO update; for MADDPG every ``--checkpoint-every``
missions and at the end, together with its replay buffer (``latest_replay_buffer.npz``), so
that a resumed run is bit-identical to an uninterrupted one; ``config.yaml``, the
configuration the checkpoints are trained with, which ``--resume`` checks), ``best_model.zip`` (best
evaluation SEE on the true channel) and ``final_model.zip``. Evaluate with
``python -m sagin.evaluate RUN``.
"""

from __future__ import annotations

import os

# One BLAS thread unless the user says otherwise: the simulator's linear algebra is many small
# batched problems, slower with contending BLAS threads (docs/PERFORMANCE.md).
# It has to be set before numpy is first imported.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import errno
import json
import shutil
import sys
import time
from datetime import datetime
from pathlib import Path
from typing import Any

import yaml

from sagin import cli
from sagin.atomic import WriteError
from sagin.config import (
    Config,
    ConfigError,
    TrainConfig,
    differing_keys,
    from_dict,
    load_config_file,
    to_dict,
)
from sagin.env.missions import RunFolderError, read_run_meta
from sagin.provenance import provenance
from sagin.variants import VARIANTS, get_variant

DEFAULT_ALGO = "mappo-rbhr-ckm"
"""The variant ``train.py`` trains when ``--algo`` is not given: the paper's proposal."""
TRAINED_CONFIG = Path("checkpoints") / "config.yaml"
"""The resolved configuration the run's checkpoints are trained with, written beside them when
training starts: ``--resume`` refuses a ``config.yaml`` that differs from it (a checkpoint
continued under another configuration is not a continuation)."""
RESUME_MAY_CHANGE = ("train.episodes",)
"""The keys a resume may change: ``--episodes`` extends the budget."""


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(
        description="Train the paper's learned variants on SB3",
        formatter_class=cli.HelpFormatter,
    )
    ap.add_argument(
        "--algo",
        default=None,
        choices=list(VARIANTS),
        help=f"learned variant (default: {DEFAULT_ALGO})",
    )
    cli.add_config_arguments(
        ap, profile_help="configuration profile (paper: Table III, about 2 h on 2 cores; "
        "quick: 11 min)",
    )  # fmt: skip
    ap.add_argument("--seed", type=int, default=0, help="seed of the networks and the missions")
    ap.add_argument("--episodes", type=int, default=None, help="training missions (train.episodes)")
    ap.add_argument("--resume", default=None, metavar="RUN", help="continue this run folder")
    ap.add_argument("--device", default="auto", help="torch device: auto, cpu, cuda, ...")
    ap.add_argument("--logdir", default="logs", help="parent folder of the run folders")
    ap.add_argument("--eval-every", type=int, default=None, help="missions between evaluations")
    ap.add_argument(
        "--eval-episodes",
        type=int,
        default=10,
        help="model-selection missions per evaluation (the final model is a candidate too)",
    )
    ap.add_argument(
        "--checkpoint-every",
        type=int,
        default=None,
        help="missions between checkpoints (MADDPG: also its latest.zip and replay buffer)",
    )
    ap.add_argument(
        "--no-progress", action="store_true", help="no progress lines (missions, ETA, SEE)"
    )
    ap.add_argument(
        "--verbose", type=int, default=0, choices=[0, 1, 2], help="SB3's own tables (1) and more"
    )
    ap.add_argument(
        "--torch-threads",
        type=int,
        default=1,
        help="torch intra-op threads (1 is fastest on 2 cores for these networks)",
    )
    return ap.parse_args(argv)


def _check_updates(algo: str, cfg: Config) -> None:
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


def _check_device(device: str) -> None:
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


def _new_run(args: argparse.Namespace) -> tuple[Path, Config, dict[str, Any]]:
    algo, profile = args.algo or DEFAULT_ALGO, cli.profile_of(args)
    extra = [] if args.episodes is None else [f"train.episodes={args.episodes}"]
    overrides = [*cli.overrides_of(args), *extra]
    cfg = cli.config_from_args(args, extra)
    from sagin.env.missions import training_seeds, validation_seeds

    _check_updates(algo, cfg)  # before any folder
    validation_seeds(args.seed, cfg.train.episodes, args.eval_episodes)
    run_dir = cli.run_folder(None, args.logdir, algo, profile, f"s{args.seed}")
    missions = training_seeds(args.seed, cfg.train.episodes)
    meta = {
        "algo": algo,
        "profile": profile,
        "seed": args.seed,
        "training_missions": [missions[0], missions[-1]],
        "overrides": overrides,
        "config_file": args.config,
        "created": run_dir.name.rsplit("__", 1)[1],
        "provenance": provenance(),
    }
    _write_config(run_dir, cfg)
    _write_atomic(run_dir / "run.json", json.dumps(meta, indent=2))
    return run_dir, cfg, meta


_write_atomic = cli.write_text_atomic


def _write_config(run_dir: Path, cfg: Config) -> None:
    """``config.yaml`` and its copy beside the checkpoints (:data:`TRAINED_CONFIG`)."""
    text = yaml.safe_dump(to_dict(cfg), sort_keys=False)
    _write_atomic(run_dir / "config.yaml", text)
    _write_atomic(run_dir / TRAINED_CONFIG, text)


def _check_trained_config(run_dir: Path, cfg: Config) -> None:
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


def _resumed_run(args: argparse.Namespace) -> tuple[Path, Config, dict[str, Any]]:
    given = [*cli.given_config_flags(args), *(["--algo"] if args.algo is not None else [])]
    if given:
        raise ConfigError(f"--resume takes the run's own configuration: drop {'/'.join(given)}")
    run_dir = Path(args.resume)
    if not run_dir.is_dir():
        raise ConfigError(f"--resume {run_dir}: no such run folder")
    meta = read_run_meta(run_dir)
    cfg = load_config_file(run_dir / "config.yaml")
    _check_trained_config(run_dir, cfg)
    if args.episodes is not None:
        cfg = from_dict(
            Config, {**to_dict(cfg), "train": {**to_dict(cfg.train), "episodes": args.episodes}}
        )
    from sagin.env.missions import validation_seeds

    _check_updates(meta["algo"], cfg)
    validation_seeds(int(meta["seed"]), cfg.train.episodes, args.eval_episodes)
    # The run's files say what it became: config.yaml holds the extended budget, run.json
    # each resume with its code version.
    resume = {
        "at": datetime.now().strftime("%Y%m%d-%H%M%S"),
        "episodes": cfg.train.episodes,
        "provenance": provenance(),
    }
    meta.setdefault("resumes", []).append(resume)
    _write_config(run_dir, cfg)
    _write_atomic(run_dir / "run.json", json.dumps(meta, indent=2))
    return run_dir, cfg, meta


def main(argv: list[str] | None = None) -> int:
    # extensions named by SAGIN_PLUGINS / entry points (--algo)
    if (refused := cli.load_plugins()) is not None:
        return refused
    args = parse_args(argv)
    try:
        _check_device(args.device)
        run_dir, cfg, meta = _resumed_run(args) if args.resume else _new_run(args)
    except (ConfigError, FileNotFoundError, FileExistsError) as exc:
        return cli.refuse(exc)
    except RunFolderError as exc:
        return cli.refuse(exc, "error")
    except WriteError as exc:
        return _write_failed(exc, Path(args.resume) if args.resume else None)
    try:
        return _train(args, run_dir, cfg, meta)
    except OSError as exc:
        if isinstance(exc, WriteError) or exc.errno in (errno.ENOSPC, errno.EDQUOT):
            return _write_failed(exc, run_dir)
        raise


def _write_failed(exc: OSError, run_dir: Path | None) -> int:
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
    print(
        f"error: cannot write {what}: {exc.strerror or exc}; the files written before it are "
        f"intact: {then}",
        file=sys.stderr,
    )
    return 1


def _train(args: argparse.Namespace, run_dir: Path, cfg: Config, meta: dict[str, Any]) -> int:
    """Train the run in ``run_dir`` (new or resumed), select its best model, save both."""
    # Heavy imports after argument checks, so `--help` and config errors are instant.
    import torch
    from stable_baselines3.common.callbacks import CallbackList
    from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

    from policies.callbacks import (
        AtomicCheckpointCallback,
        CheckpointFileError,
        DeferredInterrupt,
        LatestCheckpointCallback,
        MissionProgressCallback,
        SEEEvalCallback,
        SwarmMetricsCallback,
        WeightAveragingCallback,
        restore_rng_state,
        save_atomic,
    )
    from policies.factory import (
        MODEL_LOAD_ERRORS,
        ModelFileError,
        algorithm_class,
        load_model,
        make_model,
    )
    from sagin.ckm.map import CKMError, load_or_build
    from sagin.env.missions import model_policy, run_missions, training_seeds, validation_seeds
    from sagin.env.swarm import SwarmEnv
    from sagin.env.vec import SwarmVecEnv
    from sagin.phy.scenario import build_scenario

    torch.set_num_threads(max(1, args.torch_threads))
    variant = get_variant(meta["algo"])
    t0 = time.perf_counter()
    scenario = build_scenario(cfg.scenario)
    try:
        ckm = load_or_build(scenario, cfg.ckm) if variant.options.csi == "ckm" else None
    except CKMError as exc:
        if not args.resume:  # nothing trained yet: leave no orphan run folder
            shutil.rmtree(run_dir)
        print(f"error: channel knowledge map: {exc}", file=sys.stderr)
        return 2
    # Training scalars under the CKM come from the map (the agents' view, and half the cost);
    # eval/* is always on the true channel.
    options = variant.env_options(cfg, true_metrics=variant.options.csi != "ckm")
    vec = SwarmVecEnv(cfg, options, scenario=scenario, ckm=ckm)
    eval_env = SwarmEnv(
        cfg, variant.env_options(cfg, true_metrics=True), scenario=scenario, ckm=ckm
    )
    u, n_slots, tr = scenario.num_uavs, cfg.scenario.mission.num_slots, cfg.train
    steps_per_mission = n_slots  # VecEnv steps (each is U agent-steps)
    total = tr.episodes * n_slots * u
    cls = algorithm_class(variant.algorithm)
    tb = str(run_dir / "tb")
    latest = run_dir / "checkpoints" / "latest.zip"
    # Off-policy (MADDPG): the replay buffer is saved beside latest.zip.
    off_policy = issubclass(cls, OffPolicyAlgorithm)
    latest_buffer = run_dir / "checkpoints" / "latest_replay_buffer.npz"
    if args.resume:
        if not latest.is_file():
            print(f"error: {latest} not found: nothing to resume", file=sys.stderr)
            return 2
        try:  # nothing in the file is unpickled (policies.factory.load_model)
            model = load_model(
                variant.algorithm, latest, vec, cfg, device=args.device, tensorboard_log=tb
            )
        except ModelFileError as exc:
            return cli.refuse(
                f"{exc}; the run cannot continue from it: restore it (or copy a checkpoints/"
                "model_*_steps.zip over it, continuing from there), or train a new run",
                "error",
            )
        print(f"resuming {run_dir} at {model.num_timesteps} of {total} agent-steps")
        # Continue the seed's mission sequence (SB3's load reseeded the VecEnv with the model
        # seed, which replayed the missions from the first) and the global generators.
        done_missions = model.num_timesteps // (n_slots * u)
        if done_missions < tr.episodes:
            vec.seed(training_seeds(int(meta["seed"]), tr.episodes)[done_missions])
        try:
            restored = restore_rng_state(latest.with_name("latest_rng.npz"), model.num_timesteps)
        except CheckpointFileError as exc:
            return cli.refuse(exc, "error")
        if not restored:
            print("note: no generator state saved with latest.zip: the continuation samples "
                  "differently from an uninterrupted run")  # fmt: skip
        if isinstance(model, OffPolicyAlgorithm):
            if latest_buffer.is_file():
                stamp = latest_buffer.with_suffix(".json")
                try:
                    model.load_replay_buffer(latest_buffer)
                    at = json.loads(stamp.read_text())["num_timesteps"] if stamp.is_file() else None
                except (*MODEL_LOAD_ERRORS, TypeError) as exc:
                    return cli.refuse(
                        f"{latest_buffer} or {stamp.name}: not a replay buffer ({exc}); delete "
                        "both to resume with an empty buffer",
                        "error",
                    )
                assert model.replay_buffer is not None
                print(f"replay buffer restored: {model.replay_buffer.size()} slots")
                if at != model.num_timesteps:
                    # The buffer is saved every --checkpoint-every missions, the model every
                    # mission: the transitions between the two are not in the buffer.
                    print(
                        f"note: the replay buffer is from agent-step {at}, the model from "
                        f"{model.num_timesteps}: the continuation samples differently from an "
                        "uninterrupted run (a smaller --checkpoint-every saves it more often)"
                    )
            else:
                print("no saved replay buffer: it restarts empty")
    else:
        model = make_model(
            variant.algorithm,
            vec,
            cfg,
            seed=meta["seed"],
            device=args.device,
            tensorboard_log=tb,
        )
        # Each seed trains on its own block of missions (independent seeds). After the model:
        # SB3's set_random_seed seeds the VecEnv with the model's seed.
        vec.seed(training_seeds(int(meta["seed"]), tr.episodes)[0])
    eval_seeds = validation_seeds(int(meta["seed"]), tr.episodes, args.eval_episodes)
    # The device the model actually trains on (--device auto picks one).
    (meta["resumes"][-1] if args.resume else meta)["device"] = str(model.device)
    _write_atomic(run_dir / "run.json", json.dumps(meta, indent=2))
    if variant.warm_start is not None and not args.resume:
        _warm_start(model, variant.warm_start, cfg, options, scenario, ckm, meta, run_dir)

    def evaluate(m: Any) -> tuple[float, float]:
        return run_missions(eval_env, model_policy(m), eval_seeds).mean_ci

    every = args.eval_every or max(1, tr.episodes // 10)
    ckpt_every = args.checkpoint_every or max(1, tr.episodes // 10)
    progress = [] if args.no_progress else [MissionProgressCallback(tr.episodes, n_slots * u)]
    model.verbose = args.verbose  # SB3 sets up its logger (stdout tables at 1) in learn()
    averaging: list[WeightAveragingCallback] = []
    if tr.average_from is not None:
        if off_policy:
            print(
                f"note: train.average_from={tr.average_from} applies to the PPO arms; "
                f"{meta['algo']}'s final model is its last iterate"
            )
        else:
            averaging.append(
                WeightAveragingCallback(
                    start_timesteps=round(tr.average_from * tr.episodes) * n_slots * u,
                    every_calls=tr.average_every * steps_per_mission,
                    path=run_dir / "checkpoints" / "latest_average.pt",
                )
            )
    callbacks = CallbackList(
        [
            DeferredInterrupt(),  # Ctrl-C at the next step, never inside a native call
            *progress,
            SwarmMetricsCallback(),
            AtomicCheckpointCallback(
                ckpt_every * steps_per_mission, str(run_dir / "checkpoints"), "model"
            ),
            LatestCheckpointCallback(
                latest,
                # Off-policy: the model only with its replay buffer (a resume continues
                # exactly), every --checkpoint-every missions, not at every train_freq rollout.
                min_interval_steps=ckpt_every * n_slots * u if off_policy else 0,
                replay_buffer_path=latest_buffer if off_policy else None,
                replay_buffer_interval_steps=ckpt_every * n_slots * u,
            ),
            *averaging,
            selection := SEEEvalCallback(
                evaluate, every * steps_per_mission, run_dir / "best_model.zip"
            ),
        ]
    )
    remaining = total - model.num_timesteps
    print(
        f"{meta['algo']} on {cfg.scenario.uav.count} UAVs: {tr.episodes} missions = {total} "
        f"agent-steps; run folder {run_dir}"
    )
    if remaining > 0:
        try:
            model.learn(
                remaining,
                callback=callbacks,
                tb_log_name="train",
                reset_num_timesteps=not args.resume,
                progress_bar=False,  # MissionProgressCallback counts missions, not agent-steps
            )
        except CheckpointFileError as exc:  # a file saved with latest.zip (resumes only)
            return cli.refuse(exc, "error")
        except KeyboardInterrupt:  # Ctrl-C (or SIGINT): the last update is on disk
            print(
                f"\ninterrupted: {latest} holds the model after the last "
                f"{'checkpoint' if off_policy else 'finished update'}; "
                f"continue exactly where it stopped with: python train.py --resume {run_dir}",
                file=sys.stderr,
            )
            return 130
    if averaging:
        # final_model.zip is the weight average; the last update's policy is kept beside it.
        save_atomic(run_dir / "last_iterate_model.zip", model.save)
        averaged, start = averaging[0].apply(), averaging[0].start_timesteps // (n_slots * u)
        print(
            f"final model: the mean of {averaging[0].n_averaged} policies sampled every "
            f"{tr.average_every} missions past mission {start}"
            if averaged
            else "note: no policy was sampled past train.average_from (the run ended first): "
            "the final model is the last iterate",
            "(last iterate: last_iterate_model.zip)",
        )
    save_atomic(run_dir / "final_model.zip", model.save)
    mean, ci = evaluate(model)
    # The final model is a model-selection candidate like every periodic evaluation.
    kept = selection.consider(model, mean, "final")
    print(
        f"final model: SEE {mean:.1f} ± {ci:.1f} bit/J on {len(eval_seeds)} model-selection "
        f"missions [{time.perf_counter() - t0:.0f} s]; best_model.zip is the "
        f"{'final' if kept else 'best periodic'} model; evaluate: "
        f"python -m sagin.evaluate {run_dir}"
    )
    return 0


def _warm_start(
    model: Any,
    teacher: str,
    cfg: Config,
    options: Any,
    scenario: Any,
    ckm: Any,
    meta: dict[str, Any],
    run_dir: Path,
) -> None:
    """Behaviour-clone the ``teacher`` into ``model`` on the seed's first training missions."""
    from policies.imitation import behaviour_clone, collect_demonstrations
    from sagin.baselines.greedy import GreedyPolicy
    from sagin.env.missions import training_seeds
    from sagin.env.swarm import SwarmEnv

    if teacher != "greedy":
        raise ValueError(f"unknown warm start {teacher!r}")
    tr = cfg.train
    t0 = time.perf_counter()
    env = SwarmEnv(cfg, options, scenario=scenario, ckm=ckm)
    seeds = training_seeds(int(meta["seed"]), tr.bc_missions)
    demos = collect_demonstrations(env, GreedyPolicy(env), seeds, tr.gamma)
    stats = behaviour_clone(
        model, demos, tr.bc_epochs, tr.batch_size, tr.bc_learning_rate, seed=int(meta["seed"])
    )
    meta["warm_start"] = {"teacher": "greedy-ckm", "missions": list(seeds), **stats._asdict()}
    (run_dir / "run.json").write_text(json.dumps(meta, indent=2))
    print(
        f"warm start: behaviour cloning of greedy-ckm on {len(seeds)} missions "
        f"({stats.samples} samples, teacher SEE {demos.see_bpj.mean():.0f} bit/J on the map): "
        f"accuracy {stats.accuracy:.3f}, cross-entropy {stats.actor_loss:.3f} "
        f"[{time.perf_counter() - t0:.0f} s]"
    )


if __name__ == "__main__":
    raise SystemExit(main())
