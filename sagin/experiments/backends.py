"""Where runs execute: local processes (default) or Ray tasks (optional ``sagin[ray]`` extra).

A backend maps :func:`~sagin.experiments.runner.execute_run` over run specs and reports each
:class:`~sagin.experiments.runner.RunResult` as it arrives (in completion order). A run that
fails, or whose process dies, comes back as ``ok=False``; the other runs go on.

``LocalBackend(workers=N)``
    ``N`` worker processes (``spawn``, a fresh process per run, so a run's torch and BLAS state
    and its memory go away with it); ``workers=0`` runs in this process, one after another
    (tests, debugging).
``RayBackend(address=None)``
    Each run is a Ray task asking for one CPU. Without ``address`` a local Ray instance is
    started (``num_cpus`` CPUs); with ``address`` (``"auto"``, ``"ray://host:10001"``) the runs
    go to an existing cluster. The run folders are written by the workers: on a cluster the
    experiment folder must be on a filesystem every node shares, and the project installed on
    every node. A run whose worker process or node is lost is rescheduled by Ray
    (``max_retries`` times) and continues from its staged checkpoints
    (:func:`~sagin.experiments.runner.execute_run`), so losing a node neither loses nor
    duplicates a run; an exception raised by a run itself is not retried.
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing as mp
import os
import signal
import threading
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, Protocol

from sagin.experiments.registry import RunSpec
from sagin.experiments.runner import RunResult, execute_run

__all__ = ["Backend", "BackendError", "LocalBackend", "RayBackend", "make_backend"]

Execute = Callable[[RunSpec, str, str | None], RunResult]
OnDone = Callable[[RunResult], None]

WORKER_ENV = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
"""One BLAS/OpenMP thread per run: runs are the unit of parallelism (see train.py)."""


class BackendError(RuntimeError):
    """A backend cannot start (e.g. Ray is not installed)."""


class Backend(Protocol):
    """Runs specs, calling ``on_done`` with each result as it arrives."""

    def run(
        self, specs: Sequence[RunSpec], root: Path, on_done: OnDone, execute: Execute = ...
    ) -> list[RunResult]: ...


def _failed(spec: RunSpec, exc: BaseException) -> RunResult:
    return RunResult(spec.run_name, False, 0.0, f"worker died: {type(exc).__name__}: {exc}")


class LocalBackend:
    """Local worker processes.

    :param workers: concurrent runs (each uses one core); 0 runs in this process.
    """

    def __init__(self, workers: int = 1) -> None:
        if workers < 0:
            raise ValueError(f"workers must be >= 0, got {workers}")
        self.workers = workers

    def run(
        self,
        specs: Sequence[RunSpec],
        root: Path,
        on_done: OnDone,
        execute: Execute = execute_run,
    ) -> list[RunResult]:
        cwd = os.getcwd()
        results: list[RunResult] = []
        if self.workers == 0:
            for spec in specs:
                results.append(execute(spec, str(root), cwd))
                on_done(results[-1])
            return results
        for key, value in WORKER_ENV.items():  # inherited by the spawned workers
            os.environ.setdefault(key, value)
        # One fresh process per run (max_tasks_per_child, Python >= 3.11 as requires-python).
        # A SIGTERM (kill, a job scheduler's stop) ends the workers as Ctrl-C does: without
        # this the driver would die and leave its runs training on, unowned.
        previous = None
        if threading.current_thread() is threading.main_thread():
            previous = signal.signal(signal.SIGTERM, _interrupt)
        try:
            return self._run_pool(specs, root, on_done, execute, cwd, results)
        finally:
            if previous is not None:
                signal.signal(signal.SIGTERM, previous)

    def _run_pool(
        self,
        specs: Sequence[RunSpec],
        root: Path,
        on_done: OnDone,
        execute: Execute,
        cwd: str,
        results: list[RunResult],
    ) -> list[RunResult]:
        with cf.ProcessPoolExecutor(
            max_workers=self.workers, mp_context=mp.get_context("spawn"), max_tasks_per_child=1
        ) as pool:
            futures = {pool.submit(execute, spec, str(root), cwd): spec for spec in specs}
            try:
                for fut in cf.as_completed(futures):
                    try:
                        res = fut.result()
                    except Exception as exc:  # a crashed worker process (BrokenProcessPool)
                        res = _failed(futures[fut], exc)
                    results.append(res)
                    on_done(res)
            except KeyboardInterrupt:
                # Stop now rather than wait for the running runs (their folders stay
                # unfinished and are continued or redone next time). The pool has no public
                # way to end its workers, hence the private attribute.
                for proc in list(getattr(pool, "_processes", {}).values()):
                    proc.terminate()
                pool.shutdown(wait=False, cancel_futures=True)
                raise
        return results


def _interrupt(signum: int, frame: object) -> None:
    """SIGTERM handler of the local backend: stop as on Ctrl-C (KeyboardInterrupt)."""
    del signum, frame
    raise KeyboardInterrupt


class RayBackend:
    """Each run a Ray task (``num_cpus=1``).

    :param address: an existing cluster (``"auto"``, ``"ray://..."``), or None to start a
        local Ray instance with ``num_cpus`` CPUs (default: all).
    :param num_cpus: CPUs of a locally started instance (ignored with ``address``).
    :param max_retries: how many times Ray reschedules a run whose worker process or node
        died (a system failure; Ray's own default is 3). The rescheduled run continues its
        staged training from the last checkpoint.
    """

    def __init__(
        self, address: str | None = None, num_cpus: int | None = None, max_retries: int = 3
    ) -> None:
        if max_retries < 0:
            raise ValueError(f"max_retries must be >= 0, got {max_retries}")
        try:
            import ray
        except ImportError:
            raise BackendError(
                "the Ray backend needs Ray: pip install 'sagin[ray]' (or pip install 'ray>=2.9')"
            ) from None
        self._ray = ray
        self.address = address
        self.num_cpus = num_cpus
        self.max_retries = max_retries

    def run(
        self,
        specs: Sequence[RunSpec],
        root: Path,
        on_done: OnDone,
        execute: Execute = execute_run,
    ) -> list[RunResult]:
        ray = self._ray
        started = not ray.is_initialized()
        if started:
            kwargs: dict[str, Any] = {
                "runtime_env": {"env_vars": dict(WORKER_ENV)},
                "include_dashboard": False,
                "log_to_driver": False,
            }
            if self.address is None:
                kwargs["num_cpus"] = self.num_cpus
            ray.init(address=self.address, **kwargs)
        try:
            task = ray.remote(num_cpus=1, max_retries=self.max_retries)(execute)
            cwd = os.getcwd()
            refs = {task.remote(spec, str(Path(root).resolve()), cwd): spec for spec in specs}
            pending = list(refs)
            results: list[RunResult] = []
            while pending:
                ready, pending = ray.wait(pending, num_returns=1)
                try:
                    res = ray.get(ready[0])
                except Exception as exc:  # retries spent, or the run raised (RayTaskError)
                    res = _failed(refs[ready[0]], exc)
                results.append(res)
                on_done(res)
            return results
        finally:
            if started:
                ray.shutdown()


def make_backend(
    name: str, workers: int = 1, address: str | None = None
) -> LocalBackend | RayBackend:
    """``local`` or ``ray`` (a local Ray instance with ``workers`` CPUs unless ``address``)."""
    if name == "local":
        return LocalBackend(workers)
    if name == "ray":
        return RayBackend(address, num_cpus=None if address else max(1, workers))
    raise ValueError(f"backend must be 'local' or 'ray', got {name!r}")
