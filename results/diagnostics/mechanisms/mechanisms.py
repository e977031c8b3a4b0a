"""The learned rows of docs/RESULTS.md's "Mechanisms" table, from the committed evaluations.

For each claim, the pair of arms and the folders they come from, at the default channel
(L = 3), under heavy load (capacity 4) and at the rich-multipath point (`--profile
swarm20-L10`: L = 10, K = 10 dB, D = 4 lambda): the IQM ratio of the first arm to the second
with the hierarchical bootstrap 95 % CI and P(a run of the first beats a run of the second
on a mission) (`sagin.stats`, 2000 resamples, seed 0), over seeds x the 10 development
missions, of the selected models (`evaluation/`) and of the final ones (`evaluation-final/`,
where the runs have it). Run from the repository root (its output is ``mechanisms.md``
beside it):

    python results/diagnostics/mechanisms/mechanisms.py > mechanisms.md
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sagin.experiments.runfiles import read_evaluation
from sagin.stats import iqm, iqm_ratio, probability_of_improvement

R = Path("results")

# (claim, point, (first arm's folder, label), (second arm's folder, label))
PAIRS = [
    (
        "MA over fixed antennas: RBHR-CSI / NoMA",
        "L = 3",
        ("ablation/swarm20", "mappo-rbhr-csi"),
        ("ablation/swarm20", "mappo-rbhr-csi-noma"),
    ),
    (
        "MA over fixed antennas: RBHR-CSI / NoMA",
        "L = 10",
        ("sweep-channel/swarm20", "mappo-rbhr-csi-L10-K10-D4"),
        ("sweep-channel/swarm20", "mappo-rbhr-csi-noma-L10-K10-D4"),
    ),
    (
        "rigid-body over per-antenna MA: RBHR / HR",
        "L = 3",
        ("ablation/swarm20", "mappo-rbhr-csi"),
        ("ablation/swarm20", "mappo-hr-csi"),
    ),
    (
        "rigid-body over per-antenna MA: RBHR / HR",
        "L = 10",
        ("ablation/swarm20-L10", "mappo-rbhr-csi"),
        ("ablation/swarm20-L10", "mappo-hr-csi"),
    ),
    (
        "hybrid over individual reward: RBHR / RB",
        "L = 3",
        ("ablation/swarm20", "mappo-rbhr-csi"),
        ("ablation/swarm20", "mappo-rb-csi"),
    ),
    (
        "hybrid over individual reward: RBHR / RB",
        "L = 3, C = 4",
        ("sweep-load/swarm20", "mappo-rbhr-csi-C4"),
        ("sweep-load/swarm20", "mappo-rb-csi-C4"),
    ),
    (
        "hybrid over individual reward: RBHR / RB",
        "L = 10",
        ("ablation/swarm20-L10", "mappo-rbhr-csi"),
        ("ablation/swarm20-L10", "mappo-rb-csi"),
    ),
    (
        "CTDE over independent learners: RBHR-CSI / IPPO-CSI",
        "L = 3",
        ("ablation/swarm20", "mappo-rbhr-csi"),
        ("compare/swarm20-e3000", "ippo-csi"),
    ),
    (
        "CTDE over independent learners: RBHR-CSI / IPPO-CSI",
        "L = 3, C = 4",
        ("sweep-load/swarm20", "mappo-rbhr-csi-C4"),
        ("sweep-load/swarm20", "ippo-csi-C4"),
    ),
    (
        "CTDE over independent learners: RBHR-CSI / IPPO-CSI",
        "L = 10",
        ("compare/swarm20-L10", "mappo-rbhr-csi"),
        ("compare/swarm20-L10", "ippo-csi"),
    ),
    (
        "CTDE, the same MA action: HR-CSI / IPPO-CSI",
        "L = 3",
        ("ablation/swarm20", "mappo-hr-csi"),
        ("compare/swarm20-e3000", "ippo-csi"),
    ),
    (
        "CTDE, the same MA action: HR-CSI / IPPO-CSI",
        "L = 10",
        ("ablation/swarm20-L10", "mappo-hr-csi"),
        ("compare/swarm20-L10", "ippo-csi"),
    ),
    (
        "N_sh = 9 best: N_sh = 1 / N_sh = 9 (CKM)",
        "L = 3",
        ("sweep-shifts/swarm20", "N_sh-1"),
        ("sweep-shifts/swarm20", "N_sh-9"),
    ),
    (
        "N_sh = 9 best: N_sh = 1 / N_sh = 9 (CKM)",
        "L = 10",
        ("sweep-shifts/swarm20-L10", "N_sh-1"),
        ("sweep-shifts/swarm20-L10", "N_sh-9"),
    ),
]


def scores(folder: str, label: str, evaluation: str) -> np.ndarray | None:
    """(seeds, missions) SEE of ``label``'s runs in ``folder``; None if a run lacks it."""
    runs = sorted((R / folder).glob(f"{label}__s*"))
    files = [run / evaluation / "evaluation.csv" for run in runs]
    if not runs or not all(f.is_file() for f in files):
        return None
    return np.array([read_evaluation(f) for f in files])


def cell(x: np.ndarray | None, y: np.ndarray | None) -> str:
    if x is None or y is None:
        return "—"
    r, p = iqm_ratio(x, y), probability_of_improvement(x, y)
    return (f"**{r.estimate:.3f}** [{r.low:.3f}, {r.high:.3f}], P = {p.estimate:.2f} "
            f"({iqm(x):,.0f} / {iqm(y):,.0f}; {len(x)} / {len(y)} seeds)")  # fmt: skip


def main() -> None:
    print("| claim | point | selected models | final models | folders |")
    print("|---|---|---|---|---|")
    for claim, point, (fa, la), (fb, lb) in PAIRS:
        sel = cell(scores(fa, la, "evaluation"), scores(fb, lb, "evaluation"))
        fin = cell(scores(fa, la, "evaluation-final"), scores(fb, lb, "evaluation-final"))
        print(f"| {claim} | {point} | {sel} | {fin} | `{fa}/{la}`, `{fb}/{lb}` |")


if __name__ == "__main__":
    main()
