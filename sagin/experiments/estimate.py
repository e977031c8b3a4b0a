"""The cost of an experiment at a profile, projected from a measured fraction of it.

One run per arm (seed 0) trains ``E1`` missions of the profile without in-training
evaluations, then is evaluated on 3 missions; from it:

* ``c_train``: seconds per training mission, the median gap between consecutive missions'
  TensorBoard events over the second half of the missions (so start-up, evaluations and an
  off-policy learner's warm-up before ``learning_starts`` are not in it; choose ``E1`` past
  MADDPG's 10 warm-up missions, e.g. 20);
* ``fixed``: the rest of the training phase (start-up, ``train.py``'s final 3-mission
  evaluation, saving), ``train_s - E1 c_train``;
* ``c_eval``: seconds per evaluation mission, the evaluation phase / 3 (it includes building
  the env and loading the model, so it errs high).

A full learned run of ``E`` missions is then ``fixed + E c_train + (n_evals 3 + K) c_eval``
with ``train.py``'s default ``n_evals = E // max(1, E // 20)`` evaluations of 3 missions and
the final ``K``-mission evaluation; an AO run is ``K`` times its measured seconds per mission.
The experiment costs the sum over arms and seeds; on ``W`` workers, that sum / ``W`` if the
runs do not slow each other down (they each use one core).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from sagin.config import load_config
from sagin.experiments.backends import Backend
from sagin.experiments.methods import is_baseline, trains
from sagin.experiments.registry import PROFILES, Experiment, RunSpec
from sagin.experiments.runfiles import read_scalars
from sagin.experiments.runner import DONE, read_done

__all__ = ["estimate_specs", "project", "run_estimate"]

EVAL_MISSIONS = 3


def estimate_specs(experiment: Experiment, profile: str, e1: int) -> list[RunSpec]:
    """One short run per arm: ``E1`` missions, no in-training evaluation, 3 final missions."""
    specs = experiment.runs(
        profile,
        seeds=1,
        # One update per mission, so that E1 need not be a multiple of the profile's missions
        # per update (an update of k missions costs about k one-mission updates).
        extra_overrides=(f"train.episodes={e1}", "train.episodes_per_update=1"),
        train_args=("--eval-every", str(10**9), "--eval-episodes", str(EVAL_MISSIONS)),
    )
    return [s._replace(eval_episodes=EVAL_MISSIONS if trains(s.kind) else 1, seed=0) for s in specs]


def _full_episodes(spec: RunSpec, e1: int) -> int:
    """``train.episodes`` of the real run (the spec's overrides less the estimate's)."""
    mine = (f"train.episodes={e1}", "train.episodes_per_update=1")
    overrides = [o for o in spec.overrides if o not in mine]
    return load_config(spec.profile, overrides=overrides).train.episodes


def project(
    experiment: Experiment,
    profile: str,
    seeds: int,
    workers: int,
    root: Path,
    specs: list[RunSpec],
    e1: int,
) -> tuple[list[dict[str, Any]], str]:
    """Per-arm projection rows and a markdown report, from the finished estimate runs."""
    k_eval = PROFILES[profile].eval_episodes
    rows = []
    real = {s.label: s for s in experiment.runs(profile, seeds=1)}
    for spec in specs:
        run_dir = root / spec.run_name
        if not (run_dir / DONE).is_file():
            continue
        done = read_done(run_dir)
        ph = done["phases_s"]
        if trains(spec.kind):
            _, _, wall = read_scalars(run_dir / "tb")["swarm/see_bpj"]
            # The second half only: an off-policy learner (MADDPG) does not update before
            # maddpg.learning_starts transitions, so its first missions are cheaper.
            gaps = np.diff(wall)[(len(wall) - 1) // 2 :]
            c_train = float(np.median(gaps)) if len(gaps) else ph["train_s"] / e1
            fixed = max(ph["train_s"] - e1 * c_train, 0.0)
            c_eval = ph["eval_s"] / EVAL_MISSIONS
            e = _full_episodes(real[spec.label], e1)
            n_evals = e // max(1, e // 20)
            full = fixed + e * c_train + (n_evals * 3 + k_eval) * c_eval + ph.get("measure_s", 0)
            rows.append(
                {
                    "label": spec.label,
                    "episodes": e,
                    "c_train_s": c_train,
                    "fixed_s": fixed,
                    "c_eval_s": c_eval,
                    "run_s": full,
                }
            )
        else:
            per = sum(ph.values())
            full = per * (k_eval if is_baseline(spec.kind) else 1)
            rows.append(
                {
                    "label": spec.label,
                    "episodes": 0,
                    "c_train_s": 0.0,
                    "fixed_s": 0.0,
                    "c_eval_s": per,
                    "run_s": full,
                }
            )
    n_seeds = 1 if experiment.one_seed else seeds
    total = sum(r["run_s"] for r in rows) * n_seeds
    lines = [
        f"# Cost of `{experiment.name}` at profile {profile}, projected from {e1} missions",
        "",
        f"{n_seeds} seeds, {k_eval} final evaluation missions per run; measured on "
        f"this machine (see sagin/experiments/estimate.py for the model).",
        "",
        "| arm | missions E | s per training mission | fixed s | s per eval mission | "
        "one run [h] |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['label']} | {r['episodes']} | {r['c_train_s']:.3f} | {r['fixed_s']:.1f} | "
            f"{r['c_eval_s']:.2f} | {r['run_s'] / 3600:.2f} |"
        )
    lines += [
        "",
        f"**Total: {total / 3600:.1f} core-hours**; on {workers} worker(s): "
        f"**{total / 3600 / max(workers, 1):.1f} h** if the runs do not slow each other down.",
    ]
    missing = sorted({s.label for s in specs} - {r["label"] for r in rows})
    if missing:
        lines.append(f"\nNot measured (failed or unavailable): {', '.join(missing)}.")
    return rows, "\n".join(lines) + "\n"


def run_estimate(
    experiment: Experiment,
    profile: str,
    seeds: int,
    workers: int,
    root: Path,
    backend: Backend,
    e1: int,
    progress: bool = True,
) -> Path:
    """Run the fraction, project the cost, write ``estimate.md`` in ``root``."""
    from sagin.experiments.driver import run_experiment

    specs = estimate_specs(experiment, profile, e1)
    run_experiment(experiment, specs, root, backend, profile, progress=progress)
    _, md = project(experiment, profile, seeds, workers, root, specs, e1)
    path = root / "estimate.md"
    path.write_text(md)
    print(md)
    return path
