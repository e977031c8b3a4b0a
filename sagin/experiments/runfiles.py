"""The files of a finished run that the experiments read back: the evaluations'
``evaluation.csv`` and ``training.csv`` from the TensorBoard events.

==================================  ==========================================================
``evaluation/evaluation.csv``       one row per evaluation mission on the true channel
                                    (learned runs: the selected model, ``best_model.zip``)
``evaluation-final/evaluation.csv`` learned runs: the same missions flown by ``final_model.zip``
``evaluation-last/evaluation.csv``  with weight averaging: ``last_iterate_model.zip``
``training.csv``                    learned runs: one row per training mission (from ``tb/``)
==================================  ==========================================================
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

__all__ = [
    "EVALUATION",
    "FINAL_EVALUATION",
    "LAST_ITERATE_EVALUATION",
    "TRAINING_TAGS",
    "read_evaluation",
    "read_scalars",
    "read_training",
    "write_training_csv",
]

EVALUATION = "evaluation"
"""Folder of a run's final evaluation (learned runs: of the selected model)."""
FINAL_EVALUATION = "evaluation-final"
"""Folder of a learned run's final model's evaluation, on the same missions."""
LAST_ITERATE_EVALUATION = "evaluation-last"
"""With weight averaging: ``last_iterate_model.zip`` (the last update's policy) on the same
missions as the other two."""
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
