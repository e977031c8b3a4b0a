"""Execute one run of an experiment into its run folder (in whatever process a backend chose).

A run folder ``<root>/<label>__s<seed>/`` is *finished* when ``done.json`` exists: it is
written last, atomically (write, then rename). Everything else is staged: a learned run trains
in ``<root>/.staging/<run>/`` and is moved into place when training has finished, and a run
folder without ``done.json`` (failed after the move) is deleted and redone, never completed or
mixed with a new attempt. A training interrupted in the staging folder (a killed driver, a
machine shut down) is *continued* by the next attempt (:func:`policies.runs.resumed_run`, as
``train.py --resume``), when it trained with the configuration its spec resolves to now
(:func:`resumable_training`): the continuation is bit-identical to an uninterrupted run, so
nothing but the time since its last checkpoint is lost (PPO: the last update; MADDPG:
:data:`~sagin.experiments.methods.OFF_POLICY_CHECKPOINTS` per run). What each kind of run
does is its method's (:mod:`sagin.experiments.methods`); the files the experiments read back
are :mod:`sagin.experiments.runfiles`'.

What a finished run folder holds:

=================================  ============================================================
``config.yaml``, ``run.json``      the resolved configuration and the run's metadata
``tb/``, ``*_model.zip``           learned runs: the training's TensorBoard events and models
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
import json
import platform
import shutil
import sys
import time
import traceback
from collections.abc import Iterator
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from sagin.atomic import write_json_atomic
from sagin.experiments.configs import config_drift
from sagin.experiments.methods import METHODS, get_method
from sagin.experiments.registry import RunSpec
from sagin.experiments.runfiles import EVALUATION, FINAL_EVALUATION, read_evaluation

__all__ = [
    "LockedError",
    "RunResult",
    "execute_run",
    "held_lock",
    "is_finished",
    "read_done",
    "read_spec",
    "resumable_training",
    "write_json_atomic",
]

DONE = "done.json"
"""Written last, atomically: the run is finished."""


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
    a resume can continue it: a learned run's only folder there, with
    ``checkpoints/latest.zip``, the spec's algorithm and seed in its ``run.json``, and the
    configuration the spec resolves to now (:func:`~sagin.experiments.configs.config_drift`).
    None otherwise: the attempt is then redone from scratch, never continued under another
    configuration."""
    method = METHODS.get(spec.kind)
    if method is None or not method.trains or not staging.is_dir():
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


def _execute(
    spec: RunSpec, run_dir: Path, staging: Path, resume: Path | None = None
) -> dict[str, float]:
    """The phases of one run by its kind's method (:mod:`sagin.experiments.methods`); returns
    their wall times [s]. ``resume``: the training folder of an interrupted attempt to
    continue (:func:`resumable_training`)."""
    import torch

    from sagin import plugins

    plugins.load_plugins()  # a plugin's variant, method or channel model, in this worker too
    torch.set_num_threads(1)  # one core per run, as train.py's default
    return get_method(spec.kind).run(spec, run_dir, staging, resume)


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
