"""Finished experiment runs on disk, for the aggregation tests of the sweeps.

:func:`fake_run` writes what a finished run leaves behind that the aggregation reads: its
``done.json`` and one ``evaluation.csv`` per evaluation folder (``evaluation``,
``evaluation-final``, a transfer's ``evaluation-final-U10``, ...), one row per mission from
seed 20000 on.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

from sagin.experiments.registry import RunSpec


def write_evaluation(folder: Path, policy: str, see: list[float]) -> None:
    """``folder/evaluation.csv`` with one mission per value of ``see`` [bit/J]."""
    folder.mkdir(parents=True, exist_ok=True)
    with open(folder / "evaluation.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["policy", "seed", "see_bpj", "secrecy_bits", "energy_j", "arrival_error_m"])
        for k, x in enumerate(see):
            w.writerow([policy, 20_000 + k, x, 1.0, 1.0, 0.0])


def fake_run(root: Path, spec: RunSpec, evaluations: dict[str, list[float]]) -> None:
    """The finished run of ``spec`` under ``root`` with these evaluation folders."""
    run = root / spec.run_name
    for folder, see in evaluations.items():
        write_evaluation(run / folder, spec.variant, see)
    (run / "done.json").write_text(json.dumps({"spec": spec._asdict(), "wall_s": 1.0}))
