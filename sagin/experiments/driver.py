"""Run an experiment: skip finished runs, prepare shared inputs, map the rest, aggregate."""

from __future__ import annotations

import os
import shutil
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import NamedTuple

from sagin.experiments.backends import Backend, Execute
from sagin.experiments.configs import config_drift
from sagin.experiments.methods import METHODS
from sagin.experiments.registry import EXPERIMENTS, Experiment, RunSpec, expected_cost
from sagin.experiments.runfiles import EVALUATION, FINAL_EVALUATION, LAST_ITERATE_EVALUATION
from sagin.experiments.runner import (
    DONE,
    LockedError,
    RunResult,
    execute_run,
    held_lock,
    is_finished,
    read_done,
    read_spec,
    write_json_atomic,
)

__all__ = [
    "ExperimentReport",
    "MixedRunError",
    "available",
    "default_root",
    "prepare_ckms",
    "run_experiment",
]


class MixedRunError(RuntimeError):
    """A finished run folder holds a different run than the one asked for."""


class ExperimentReport(NamedTuple):
    """What one invocation did."""

    planned: list[RunSpec]
    """The runs of the experiment whose arms are available."""
    skipped: list[RunSpec]
    """Already finished (not run again)."""
    results: list[RunResult]
    unavailable: dict[str, str]
    """label -> why it cannot run here (a variant or baseline not in this checkout)."""
    outputs: list[Path]
    wall_s: float

    @property
    def failed(self) -> list[RunResult]:
        return [r for r in self.results if not r.ok]


def default_root(name: str, profile: str) -> Path:
    """``logs/experiments/<name>/<profile>/`` (profiles never share run folders)."""
    return Path("logs") / "experiments" / name / profile


def available(spec: RunSpec) -> str | None:
    """Why ``spec`` cannot run in this checkout, or None if it can."""
    method = METHODS.get(spec.kind)
    if method is None:
        return f"run kind {spec.kind!r} has no method (sagin.experiments.methods)"
    if method.baseline:
        return None
    from sagin.variants import VARIANTS

    if spec.variant not in VARIANTS:
        return f"variant {spec.variant!r} is not in sagin.variants.VARIANTS"
    return None


def _check_same(spec: RunSpec, run_dir: Path) -> None:
    found = read_spec(run_dir)
    if found != spec:
        raise MixedRunError(
            f"{run_dir} is a finished run of another spec ({found}); not {spec}. Use another "
            f"--root, or delete the folder to redo it."
        )
    drift = config_drift(spec, run_dir)
    if drift:
        more = f" and {len(drift) - 3} more" if len(drift) > 3 else ""
        raise MixedRunError(
            f"{run_dir} is a finished run of the same spec but another configuration than "
            f"profile {spec.profile!r} resolves to now ({'; '.join(drift[:3])}{more}): the "
            f"profile's defaults changed since it ran. Use another --root, or delete the "
            f"folder to redo it."
        )


def _same_run(spec: RunSpec, source: Path) -> bool:
    """Whether the finished run in ``source`` is a run of ``spec``, and may stand for it.

    A run is its variant, kind, seed, profile, evaluation, ``train.py`` arguments and
    evaluation block, and the configuration these resolve to. The experiment, the arm's label
    and the spelling of the overrides are not part of it: ``ablation`` with ``--set
    scenario.channel.num_paths=10`` and ``sweep-channel``'s ``L10:K10:D4`` point (which also
    sets K, D and the largest shift to their defaults) train the same model. Where the
    overrides are spelled differently, the folder's ``config.yaml`` must be there to show it.

    What the configuration does not show, and so refuses a copy: a run of an experiment that
    times its runs one at a time (``Experiment.serial``: its timings are its own) on either
    side, and a run that flew extra evaluations (an experiment's transfers, its
    ``evaluation-<suffix>`` folders) on either side: the copy would lack the target's or
    bring the source's, whose settings no file records. (The target's side is checked once,
    by :func:`reuse_finished`.)
    """
    try:
        found = read_spec(source)
    except (OSError, ValueError):
        return False
    unnamed = found._replace(experiment=spec.experiment, label=spec.label, overrides=spec.overrides)
    if unnamed != spec:
        return False
    if found.overrides != spec.overrides and not (source / "config.yaml").is_file():
        return False
    if getattr(EXPERIMENTS.get(found.experiment), "serial", False):
        return False
    if any(p.is_dir() and p.name not in _OWN_EVALUATIONS for p in source.glob("evaluation*")):
        return False
    return not config_drift(spec, source)  # also: run under a profile's earlier defaults


_OWN_EVALUATIONS = (EVALUATION, FINAL_EVALUATION, LAST_ITERATE_EVALUATION)
"""Every run's own evaluation folders (its selected, final and last-iterate models)."""


def _finished_elsewhere(spec: RunSpec, root: Path, experiments_dir: Path) -> list[Path]:
    """The finished run folders of other experiments (or other roots) that may hold ``spec``'s
    run: first those with its root's and run's name, then every other one, in name order."""
    here = root.resolve()
    same_name = sorted(experiments_dir.glob(f"*/{root.name}/{spec.run_name}"))
    others = sorted(p for p in experiments_dir.glob(f"*/*/*__s{spec.seed}") if p not in same_name)
    return [
        p
        for p in (*same_name, *others)
        if p.is_dir() and p.parent.resolve() != here and is_finished(p)
    ]


def reuse_finished(
    spec: RunSpec, root: Path, experiments_dir: Path, experiment: Experiment | None = None
) -> Path | None:
    """Copy a finished run of the same spec from another experiment, if there is one.

    ``compare`` and ``ablation`` share MAPPO-RBHR-CSI: the same variant, seed, profile,
    configuration and evaluation make the same run, so it is trained once (:func:`_same_run`;
    the label and the spelling of the overrides may differ). The copy is staged and renamed
    into place, and its ``done.json`` says where it came from.
    """
    wanted = experiment or EXPERIMENTS.get(spec.experiment)
    if wanted is not None and (
        wanted.serial or wanted.transfer_evaluations(spec, [EVALUATION, FINAL_EVALUATION])
    ):
        return None  # its own timings, or transfers a copy would lack (_same_run)
    for source in _finished_elsewhere(spec, root, experiments_dir):
        if not _same_run(spec, source):
            continue
        staging = root / ".staging" / spec.run_name
        shutil.rmtree(staging, ignore_errors=True)
        shutil.copytree(source, staging)
        done = read_done(staging)
        done["spec"] = spec._asdict()
        done["reused_from"] = str(source)
        (staging / DONE).unlink()
        target = root / spec.run_name
        shutil.rmtree(target, ignore_errors=True)
        os.replace(staging, target)
        write_json_atomic(target / DONE, done)
        return source
    return None


def prepare_ckms(specs: Sequence[RunSpec]) -> int:
    """Build (or find) every CKM the runs need, once, before they start in parallel.

    :returns: the number of distinct maps.
    """
    from sagin.ckm.map import cache_path, load_or_build
    from sagin.config import load_config
    from sagin.phy.scenario import build_scenario

    seen: set[Path] = set()
    for spec in specs:
        method = METHODS.get(spec.kind)
        if method is None or not method.uses_ckm(spec):
            continue
        cfg = load_config(spec.profile, overrides=list(spec.overrides))
        scenario = build_scenario(cfg.scenario)
        path = cache_path(scenario, cfg.ckm)
        if path not in seen:
            seen.add(path)
            load_or_build(scenario, cfg.ckm, progress=False)
    return len(seen)


def run_experiment(
    experiment: Experiment,
    specs: Sequence[RunSpec],
    root: Path,
    backend: Backend,
    profile: str,
    execute: Execute = execute_run,
    progress: bool = True,
    experiments_dir: Path | None = None,
) -> ExperimentReport:
    """Run the unfinished ``specs`` of ``experiment`` on ``backend``, then aggregate all.

    A finished run (``done.json``) is skipped when it is the same spec and refused
    (:class:`MixedRunError`) when it is not; an unfinished folder is continued (a staged
    training of the spec's configuration) or redone from scratch by the runner. Runs start
    longest first (:func:`expected_cost`).

    :param experiments_dir: where other experiments' folders are (``logs/experiments``): a
        finished identical run there is copied instead of run again (:func:`reuse_finished`).
    """

    root.mkdir(parents=True, exist_ok=True)
    try:
        with held_lock(root / ".driver.lock", f"experiment folder {root}"):
            return _run_owned(
                experiment, specs, root, backend, profile, execute, progress, experiments_dir
            )
    except LockedError as exc:
        raise ValueError(f"{exc}: wait for it or stop it (one driver per folder)") from None


class RunsETA:
    """The time left of an experiment's runs, from the runs finished so far.

    Seconds per unit of :func:`~sagin.experiments.registry.expected_cost` measured on the
    finished runs, times the cost left, shared by the runs that go on at once.

    :param costs: expected cost of every run to do, by run name.
    :param parallel: runs that go on at once (the backend's workers).
    """

    def __init__(self, costs: dict[str, float], parallel: int) -> None:
        self.costs = dict(costs)
        self.parallel = max(1, parallel)
        self.done_cost = 0.0
        self.done_wall_s = 0.0
        self.done: set[str] = set()

    def finished(self, run_name: str, wall_s: float) -> str:
        """Record a finished run; the progress line (``3/15 runs, about 42 min left``)."""
        self.done.add(run_name)
        cost = self.costs.get(run_name, 1.0)
        self.done_cost += cost
        self.done_wall_s += wall_s
        n, total = len(self.done), len(self.costs)
        left_cost = sum(c for r, c in self.costs.items() if r not in self.done)
        if n >= total or left_cost <= 0:
            return f"{n}/{total} runs"
        s_per_cost = self.done_wall_s / max(self.done_cost, 1e-9)
        runs_left = total - n
        left_s = left_cost * s_per_cost / min(self.parallel, runs_left)
        return f"{n}/{total} runs, about {_minutes(left_s)} left"


def _minutes(seconds: float) -> str:
    m = seconds / 60
    return f"{m:.0f} min" if m < 90 else f"{m / 60:.1f} h"


def _parallel_runs(backend: Backend) -> int:
    """Runs a backend keeps going at once: its workers (a cluster's CPUs; 1 if unknown)."""
    for name in ("workers", "num_cpus"):
        value = getattr(backend, name, None)
        if isinstance(value, int) and value > 0:
            return value
    return 1


def _check_transfers(experiment: Experiment, specs: Sequence[RunSpec]) -> None:
    """Refuse a run whose extra evaluations (the experiment's transfers, flown after its
    training) would not resolve to a valid configuration with its overrides, e.g. an
    experiment-wide ``--set ckm.refresh.samples_per_slot=2`` under a transfer to a map
    without error: the error names the run, the evaluation and the key, before any run starts.

    :raises ConfigError: naming the run, its evaluation folder and the key.
    """
    from sagin.config import ConfigError, load_config

    for spec in specs:
        seen: set[tuple[str, ...]] = set()
        for folder, sets in experiment.transfer_evaluations(spec, [EVALUATION, FINAL_EVALUATION]):
            if sets in seen:
                continue
            seen.add(sets)
            try:
                load_config(spec.profile, None, [*spec.overrides, *sets])
            except ConfigError as exc:
                raise ConfigError(
                    f"{spec.run_name}'s evaluation {folder} (--set {' --set '.join(sets)}) "
                    f"would fail after training: {exc}"
                ) from None


def _run_owned(
    experiment: Experiment,
    specs: Sequence[RunSpec],
    root: Path,
    backend: Backend,
    profile: str,
    execute: Execute,
    progress: bool,
    experiments_dir: Path | None,
) -> ExperimentReport:
    """:func:`run_experiment` once this process owns the experiment folder."""
    from tqdm import tqdm

    from sagin.experiments.aggregate import aggregate

    t0 = time.perf_counter()
    unavailable: dict[str, str] = {}
    planned = []
    for spec in specs:
        why = available(spec)
        if why is None:
            planned.append(spec)
        else:
            unavailable[spec.label] = why
    skipped, todo = [], []
    for spec in planned:
        run_dir = root / spec.run_name
        if is_finished(run_dir):
            _check_same(spec, run_dir)
            skipped.append(spec)
        elif (
            experiments_dir is not None
            and experiments_dir.is_dir()
            and (source := reuse_finished(spec, root, experiments_dir, experiment))
        ):
            print(f"reused {source} for {spec.run_name}", flush=True)
            skipped.append(spec)
        else:
            todo.append(spec)
    todo.sort(key=expected_cost, reverse=True)  # stable: the registry's order among equals
    _check_transfers(experiment, todo)  # before any training, not after it
    for label, why in unavailable.items():
        print(f"warning: {experiment.name}: skipping {label}: {why}", file=sys.stderr)
    print(
        f"{experiment.name} ({experiment.paper_ref}), profile {profile}: {len(planned)} runs, "
        f"{len(skipped)} finished, {len(todo)} to run; folder {root}",
        flush=True,
    )
    if todo:
        n_maps = prepare_ckms(todo)
        if n_maps:
            print(f"channel knowledge maps ready: {n_maps}", flush=True)
    bar = tqdm(total=len(todo), unit="run", disable=not progress or not todo, dynamic_ncols=True)

    eta = RunsETA({s.run_name: expected_cost(s) for s in todo}, _parallel_runs(backend))

    def on_done(res: RunResult) -> None:
        left = eta.finished(res.run_name, res.wall_s)
        if res.ok:
            see = f", SEE {res.see_bpj:,.0f} bit/J" if res.see_bpj == res.see_bpj else ""
            bar.write(f"done   {res.run_name} in {res.wall_s:.0f} s{see}; {left}")
        else:
            bar.write(f"FAILED {res.run_name} after {res.wall_s:.0f} s: {res.error}; {left}")
        bar.update(1)

    try:
        results = backend.run(todo, root, on_done, execute) if todo else []
    finally:
        bar.close()
    outputs = aggregate(experiment, root, planned, profile)
    return ExperimentReport(
        planned, skipped, results, unavailable, outputs, time.perf_counter() - t0
    )
