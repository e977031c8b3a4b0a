"""Execute one run of an experiment into its run folder (in whatever process a backend chose).

A run folder ``<root>/<label>__s<seed>/`` is *finished* when ``done.json`` exists: it is
written last, atomically (write, then rename). Everything else is staged: a learned run trains
in ``<root>/.staging/<run>/`` and is moved into place when training has finished, and a run
folder without ``done.json`` (failed after the move) is deleted and redone, never completed or
mixed with a new attempt. A training interrupted in the staging folder (a killed driver, a
machine shut down) is *continued* by the next attempt, with ``train.py --resume``, when it
trained with the configuration its spec resolves to now (:func:`resumable_training`): the
continuation is bit-identical to an uninterrupted run, so nothing but the time since its
last checkpoint is lost (PPO: the last update; MADDPG: :data:`OFF_POLICY_CHECKPOINTS` per run).

What a finished run folder holds:

=================================  ============================================================
``config.yaml``, ``run.json``      the resolved configuration and the run's metadata
``tb/``, ``*_model.zip``           learned runs: ``train.py``'s TensorBoard events and models
``training.csv``                   learned runs: one row per training mission (from ``tb/``)
``evaluation/evaluation.csv``      one row per evaluation mission on the true channel (learned
                                   runs: the selected model, ``best_model.zip``)
``evaluation-final/evaluation.csv``  learned runs: the same missions flown by ``final_model.zip``
``evaluation-last/evaluation.csv``   runs with weight averaging: the same missions flown by
                                   ``last_iterate_model.zip``
``counters.json``                  CSI acquisitions per mission; multiplications and measured
                                   inference time per slot (learned: counted from the loaded
                                   networks; AO: from its own loops)
``log.txt``                        everything the run printed
``done.json``                      the spec, phase wall times (of the last attempt when
                                   ``resumed``), the SEE summary
=================================  ============================================================
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy: see train.py

import contextlib
import csv
import importlib.util
import json
import platform
import shutil
import sys
import time
import traceback
from collections.abc import Callable, Iterator
from pathlib import Path
from types import ModuleType
from typing import Any, NamedTuple

import numpy as np
import yaml

from sagin.atomic import write_json_atomic
from sagin.experiments.configs import config_drift, resolved_config, uses_maddpg
from sagin.experiments.registry import RunSpec, eval_seed

__all__ = [
    "EVALUATION",
    "FINAL_EVALUATION",
    "LockedError",
    "RunResult",
    "execute_run",
    "held_lock",
    "is_finished",
    "read_evaluation",
    "read_scalars",
    "read_spec",
    "read_training",
    "resumable_training",
    "write_json_atomic",
    "write_training_csv",
]

DONE = "done.json"
EVALUATION = "evaluation"
"""Folder of a run's final evaluation (learned runs: of the selected model)."""
FINAL_EVALUATION = "evaluation-final"
"""Folder of a learned run's final model's evaluation, on the same missions."""
LAST_ITERATE_EVALUATION = "evaluation-last"
"""With weight averaging: ``last_iterate_model.zip`` (the last update's policy) on the same
missions as the other two."""
OFF_POLICY_CHECKPOINTS = 30
"""Checkpoints of an off-policy (MADDPG) training run by an experiment: its model, generators
and replay buffer together (a buffer of 10^5 agent transitions, saved whole each time); an
on-policy run saves its model at every update."""
TRAINING_TAGS: dict[str, tuple[str, ...]] = {
    "train_see_bpj": ("swarm/see_bpj",),
    "episode_return": ("swarm/episode_return",),
    "value_loss": ("train/value_loss", "train/critic_loss"),
    "eval_see_bpj": ("eval/see_bpj",),
}
"""``training.csv`` columns and the TensorBoard scalars they come from (the first one logged).
``swarm/*`` is logged once per finished mission (for CKM variants it is the map's estimate, see
train.py); ``eval/see_bpj`` every ``--eval-every`` missions on the true channel; the critic
loss is SB3's ``train/value_loss`` (PPO: of the update logged with that mission, i.e. after
the previous mission) or MADDPG's ``train/critic_loss``."""


class RunResult(NamedTuple):
    """What a backend hands back for one run."""

    run_name: str
    ok: bool
    wall_s: float
    error: str = ""
    see_bpj: float = float("nan")
    """Mean SEE of the final evaluation [bit/J] (NaN for probes and failures)."""


def is_finished(run_dir: Path) -> bool:
    """A run folder is finished when its ``done.json`` exists (written last, atomically)."""
    return (run_dir / DONE).is_file()


def read_done(run_dir: Path) -> dict[str, Any]:
    """A finished run's ``done.json``; a file that is not its JSON raises ``ValueError``
    naming it (a truncated copy, an edited file)."""
    path = run_dir / DONE
    try:
        data = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(
            f"{path}: not a readable done.json ({exc}); delete it to redo the run"
        ) from None
    if not isinstance(data, dict) or not isinstance(data.get("spec"), dict):
        raise ValueError(f"{path}: holds no run spec; delete it to redo the run")
    return data


def read_spec(run_dir: Path) -> RunSpec:
    """The :class:`RunSpec` a finished run's ``done.json`` records; ``ValueError`` naming the
    file when it records none."""
    data = read_done(run_dir)["spec"]
    try:
        return RunSpec(
            **{k: tuple(v) if isinstance(v, list) else v for k, v in data.items()}  # type: ignore[arg-type]
        )
    except TypeError as exc:
        raise ValueError(f"{run_dir / DONE}: not a run spec ({exc})") from None


# ---------------------------------------------------------------------------- entry points


def _train_module() -> ModuleType:
    """``train.py`` at the repository root (it is a script, not part of the package)."""
    path = Path(__file__).resolve().parents[2] / "train.py"
    if not path.is_file():
        raise FileNotFoundError(f"{path}: train.py not found (install the project editable)")
    spec = importlib.util.spec_from_file_location("sagin_train_script", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _call(main: Callable[[list[str]], int], argv: list[str], what: str) -> None:
    print(f"$ {what} {' '.join(argv)}", flush=True)
    rc = main(argv)
    if rc != 0:
        raise RuntimeError(f"{what} exited with {rc} (see the log)")


def _sets(overrides: tuple[str, ...]) -> list[str]:
    return [arg for o in overrides for arg in ("--set", o)]


# ---------------------------------------------------------------------------- the run


@contextlib.contextmanager
def _redirected(log_path: Path) -> Iterator[None]:
    with (
        open(log_path, "a", buffering=1) as fh,
        contextlib.redirect_stdout(fh),
        contextlib.redirect_stderr(fh),
    ):
        yield


@contextlib.contextmanager
def held_lock(path: Path, what: str) -> Iterator[None]:
    """Hold an exclusive ``flock`` on ``path`` (its content: the owner's pid) for the block.

    The kernel releases it when the owner dies, even by ``kill -9``, so a lock that cannot be
    taken belongs to a live process. :raises LockedError: another live process holds it.
    """
    import fcntl

    path.parent.mkdir(parents=True, exist_ok=True)
    fh = open(path, "a+")
    try:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            fh.seek(0)
            owner = fh.read().strip() or "?"
            raise LockedError(f"{what} is held by a live process (pid {owner}): {path}") from None
        fh.seek(0)
        fh.truncate()
        fh.write(str(os.getpid()))
        fh.flush()
        yield
    finally:
        fh.close()  # releases the lock


class LockedError(RuntimeError):
    """A run folder or experiment folder that another live process owns."""


def execute_run(spec: RunSpec, root: str | Path, cwd: str | None = None) -> RunResult:
    """Run ``spec`` into ``root/spec.run_name``; never raises (failures come back in the result).

    :param root: the experiment folder (absolute for remote backends; shared by all workers).
    :param cwd: working directory to run in (relative paths such as ``ckm.cache_dir``).
    """
    t0 = time.perf_counter()
    root = Path(root)
    if cwd and Path(cwd).is_dir():
        os.chdir(cwd)
    run_dir = root / spec.run_name
    staging = root / ".staging" / spec.run_name
    log_path = root / ".staging" / f"{spec.run_name}.log"
    try:
        with held_lock(root / ".staging" / f"{spec.run_name}.lock", f"run {spec.run_name}"):
            return _execute_owned(spec, run_dir, staging, log_path, t0)
    except LockedError as exc:  # e.g. the worker of a killed driver, still running it
        return RunResult(spec.run_name, False, time.perf_counter() - t0, f"{exc}; not touched")


def resumable_training(spec: RunSpec, staging: Path) -> Path | None:
    """The training folder an interrupted attempt of ``spec`` left in ``staging``, when
    ``train.py --resume`` can continue it: a learned run's only folder there, with
    ``checkpoints/latest.zip``, the spec's algorithm and seed in its ``run.json``, and the
    configuration the spec resolves to now (:func:`~sagin.experiments.configs.config_drift`).
    None otherwise: the attempt is then redone from scratch, never continued under another
    configuration."""
    if spec.kind != "learned" or not staging.is_dir():
        return None
    folders = [p for p in staging.iterdir() if p.is_dir()]
    if len(folders) != 1 or not (folders[0] / "checkpoints" / "latest.zip").is_file():
        return None
    (trained,) = folders
    try:
        meta = json.loads((trained / "run.json").read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(meta, dict) or (meta.get("algo"), meta.get("seed")) != (
        spec.variant,
        spec.seed,
    ):
        return None
    return None if config_drift(spec, trained) else trained


def _execute_owned(
    spec: RunSpec, run_dir: Path, staging: Path, log_path: Path, t0: float
) -> RunResult:
    """:func:`execute_run` once this process owns the run's lock."""
    try:
        if run_dir.exists():
            shutil.rmtree(run_dir)
        resume = resumable_training(spec, staging)
        if resume is None:
            if staging.exists():
                shutil.rmtree(staging)
            staging.mkdir(parents=True)
            log_path.unlink(missing_ok=True)
        with _redirected(log_path):
            if resume is not None:
                print(f"continuing the interrupted training in {resume}", flush=True)
            phases = _execute(spec, run_dir, staging, resume)
        summary = _summary(run_dir)
        shutil.move(str(log_path), run_dir / "log.txt")
        shutil.rmtree(staging, ignore_errors=True)
        wall = time.perf_counter() - t0
        write_json_atomic(
            run_dir / DONE,
            {
                "spec": spec._asdict(),
                "wall_s": wall,
                "phases_s": phases,
                **summary,
                "resumed": resume is not None,
                "finished": time.strftime("%Y-%m-%dT%H:%M:%S"),
                "host": platform.node(),
                "python": sys.version.split()[0],
            },
        )
        return RunResult(spec.run_name, True, wall, see_bpj=summary.get("see_mean_bpj", np.nan))
    except BaseException as exc:  # a worker reports every failure (^C is re-raised)
        tb = traceback.format_exc()
        with contextlib.suppress(OSError):
            with open(log_path, "a") as fh:
                fh.write(tb)
        if isinstance(exc, KeyboardInterrupt):
            raise
        last = tb.strip().splitlines()[-1]
        return RunResult(
            spec.run_name, False, time.perf_counter() - t0, f"{last} (log: {log_path})"
        )


def _checkpoint_every(spec: RunSpec) -> int:
    """``train.py --checkpoint-every`` of an experiment's learned run [missions]."""
    if not uses_maddpg(spec.variant):
        return 10**9  # latest.zip is saved at every update anyway; no periodic model files
    episodes = int(resolved_config(spec)["train"]["episodes"])
    return max(1, -(-episodes // OFF_POLICY_CHECKPOINTS))


def _execute(
    spec: RunSpec, run_dir: Path, staging: Path, resume: Path | None = None
) -> dict[str, float]:
    """The phases of one run; returns their wall times [s]. ``resume``: the training
    folder of an interrupted attempt to continue (:func:`resumable_training`)."""
    import torch

    torch.set_num_threads(1)  # one core per run, as train.py's default
    phases: dict[str, float] = {}
    t = time.perf_counter()
    if spec.kind == "learned":
        train = _train_module()
        ckpt = ["--checkpoint-every", str(_checkpoint_every(spec))]
        if resume is None:
            argv = ["--algo", spec.variant, "--profile", spec.profile, "--seed", str(spec.seed),
                    "--logdir", str(staging), "--no-progress", *ckpt, *spec.train_args,
                    *_sets(spec.overrides)]  # fmt: skip
        else:  # its configuration is the spec's (resumable_training); the schedules are too
            argv = ["--resume", str(resume), "--no-progress", *ckpt, *spec.train_args]
        _call(train.main, argv, "train.py")
        (trained,) = [p for p in staging.iterdir() if p.is_dir()]
        # What only a continuation reads: MADDPG's replay buffer (2.2 GB on the paper profile)
        # and its periodic model files. The run folder keeps latest.zip, best and final.
        checkpoints = trained / "checkpoints"
        for buffer in ("latest_replay_buffer.npz", "latest_replay_buffer.json"):
            (checkpoints / buffer).unlink(missing_ok=True)
        for periodic in checkpoints.glob("model_*_steps.zip"):
            periodic.unlink()
        os.replace(trained, run_dir)
        phases["train_s"] = time.perf_counter() - t
        t = time.perf_counter()
        from sagin import evaluate

        # The selected model (best_model.zip, picked on the validation missions) and the final
        # one, scored on the same missions: a reader sees what the selection adds. With weight
        # averaging (train.average_from) the final model is the average, and the last update's
        # policy is scored too.
        models = [(run_dir, EVALUATION), (run_dir / "final_model.zip", FINAL_EVALUATION)]
        if (run_dir / "last_iterate_model.zip").is_file():
            models.append((run_dir / "last_iterate_model.zip", LAST_ITERATE_EVALUATION))
        for model, folder in models:
            _call(
                evaluate.main,
                [
                    str(model),
                    "--episodes", str(spec.eval_episodes),
                    "--seed", str(eval_seed(spec)),
                    "--no-plots",
                    "--out", str(run_dir / folder),
                ],
                "python -m sagin.evaluate",
            )  # fmt: skip
        phases["eval_s"] = time.perf_counter() - t
        t = time.perf_counter()
        write_training_csv(run_dir)
        from sagin.experiments.measure import measure_learned

        write_json_atomic(run_dir / "counters.json", measure_learned(run_dir))
        phases["measure_s"] = time.perf_counter() - t
    elif spec.kind == "ao":
        from sagin.baselines.ao.__main__ import main as ao_main

        out = staging / "run"
        _call(
            ao_main,
            [
                spec.variant,
                "--profile", spec.profile,
                "--seed", str(spec.seed),
                "--episodes", str(spec.eval_episodes),
                "--eval-seed", str(eval_seed(spec)),
                "--no-plots",
                "--out", str(out),
                *_sets(spec.overrides),
            ],
            "python -m sagin.baselines.ao",
        )  # fmt: skip
        for name in ("config.yaml", "run.json", "evaluation/evaluation.csv", "counters.json"):
            if not (out / name).is_file():
                raise FileNotFoundError(f"the AO run wrote no {name}")
        os.replace(out, run_dir)
        phases["ao_s"] = time.perf_counter() - t
    elif spec.kind == "greedy":
        from sagin.baselines import greedy

        out = staging / "run"
        _call(
            greedy.main,
            [
                "--profile", spec.profile,
                "--episodes", str(spec.eval_episodes),
                "--eval-seed", str(eval_seed(spec)),
                "--out", str(out),
                *_sets(spec.overrides),
            ],
            "python -m sagin.baselines.greedy",
        )  # fmt: skip
        os.replace(out, run_dir)
        phases["greedy_s"] = time.perf_counter() - t
    elif spec.kind == "bound":
        from sagin.baselines import bound
        from sagin.config import load_config, to_dict

        out = staging / "run"
        _call(
            bound.main,
            [
                "--profile", spec.profile,
                "--along", spec.variant,
                "--episodes", str(spec.eval_episodes),
                "--eval-seed", str(eval_seed(spec)),
                "--out", str(out / "evaluation"),
                *_sets(spec.overrides),
            ],
            "python -m sagin.baselines.bound",
        )  # fmt: skip
        cfg = load_config(spec.profile, None, list(spec.overrides))
        (out / "config.yaml").write_text(yaml.safe_dump(to_dict(cfg), sort_keys=False))
        meta = {"algo": spec.label, "along": spec.variant, "kind": "bound"}
        (out / "run.json").write_text(json.dumps(meta, indent=2))
        os.replace(out, run_dir)
        phases["bound_s"] = time.perf_counter() - t
    elif spec.kind == "probe":
        from sagin.experiments.measure import probe_counters

        run_dir.mkdir()
        cfg_yaml, counters = probe_counters(spec)
        (run_dir / "config.yaml").write_text(cfg_yaml)
        (run_dir / "run.json").write_text(json.dumps({"algo": spec.variant, "kind": "probe"}))
        write_json_atomic(run_dir / "counters.json", counters)
        phases["probe_s"] = time.perf_counter() - t
    else:
        raise ValueError(f"unknown run kind {spec.kind!r}")
    return phases


def _summary(run_dir: Path) -> dict[str, Any]:
    """SEE mean and 95 % CI over the run's evaluation missions (none for probes)."""
    path = run_dir / EVALUATION / "evaluation.csv"
    if not path.is_file():
        return {}
    from sagin.stats import mean_ci95

    see = read_evaluation(path)
    mean, ci = mean_ci95(see)
    out = {"see_mean_bpj": mean, "see_ci95_bpj": ci, "eval_missions": len(see)}
    final = run_dir / FINAL_EVALUATION / "evaluation.csv"
    if final.is_file():
        out["see_final_mean_bpj"] = float(read_evaluation(final).mean())
    return out


# ---------------------------------------------------------------------------- files


def read_evaluation(path: Path, policy: str | None = None) -> np.ndarray:
    """(K,) ``see_bpj`` of ``evaluation.csv`` (of its first policy unless ``policy`` is given)."""
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    if not rows:
        raise ValueError(f"{path}: no evaluation rows")
    name = policy if policy is not None else rows[0]["policy"]
    return np.array([float(r["see_bpj"]) for r in rows if r["policy"] == name])


def read_scalars(tb_dir: Path) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Every scalar of the TensorBoard event files under ``tb_dir``.

    :returns: ``tag -> (steps, values, wall_times)``, sorted by step; a step logged twice (a
        resumed run) keeps its last value.
    """
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    out: dict[str, list[tuple[int, float, float]]] = {}
    for events in sorted({p.parent for p in Path(tb_dir).rglob("events.out.tfevents.*")}):
        acc = EventAccumulator(str(events), size_guidance={"scalars": 0})
        acc.Reload()
        for tag in acc.Tags().get("scalars", []):
            out.setdefault(tag, []).extend((e.step, e.value, e.wall_time) for e in acc.Scalars(tag))
    result = {}
    for tag, rows in out.items():
        by_step = {s: (v, w) for s, v, w in sorted(rows, key=lambda r: r[2])}
        steps = np.array(sorted(by_step), dtype=np.int64)
        result[tag] = (
            steps,
            np.array([by_step[s][0] for s in steps]),
            np.array([by_step[s][1] for s in steps]),
        )
    return result


def write_training_csv(run_dir: Path) -> Path:
    """``training.csv``: one row per training mission, from the run's TensorBoard events.

    ``episode`` is ``agent_steps / (N U)`` (SB3 counts one step per agent and slot); a column
    is empty for the missions where its scalar was not logged.

    An existing ``training.csv`` keeps its rows of the missions the events do not cover: a run
    interrupted on one machine, committed with its ``training.csv`` (not its events) and
    resumed on another ends with the whole curve (the events win where both have a mission).
    """
    import yaml

    cfg = yaml.safe_load((run_dir / "config.yaml").read_text())
    per_mission = cfg["scenario"]["mission"]["num_slots"] * cfg["scenario"]["uav"]["count"]
    scalars = read_scalars(run_dir / "tb") if (run_dir / "tb").is_dir() else {}
    table: dict[int, dict[str, float]] = {}
    for column, tags in TRAINING_TAGS.items():
        tag = next((t for t in tags if t in scalars), None)
        if tag is not None:
            steps, values, _ = scalars[tag]
            for s, v in zip(steps, values, strict=True):
                table.setdefault(round(s / per_mission), {})[column] = float(v)
    path = run_dir / "training.csv"
    if path.is_file():
        old = read_training(path)
        for i, ep in enumerate(old["episode"].astype(int).tolist()):
            if ep not in table:
                table[ep] = {c: float(old[c][i]) for c in TRAINING_TAGS if np.isfinite(old[c][i])}
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["episode", "agent_steps", *TRAINING_TAGS])
        for ep in sorted(table):
            row = table[ep]
            w.writerow([ep, ep * per_mission, *(row.get(c, "") for c in TRAINING_TAGS)])
    return path


def read_training(path: Path) -> dict[str, np.ndarray]:
    """``training.csv`` as columns (NaN where empty)."""
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    cols = ["episode", "agent_steps", *TRAINING_TAGS]
    return {
        c: np.array([float(r[c]) if r[c] != "" else np.nan for r in rows], dtype=np.float64)
        for c in cols
    }
