"""One policy for any swarm size, ``sweep-size``: the sizes keep the load ratio, the U0 run
flies its models at every size, and the aggregation pairs each size's arms."""

from __future__ import annotations

import csv

import numpy as np
import pytest
from runfake import fake_run

from sagin.config import load_config
from sagin.experiments import EXPERIMENTS, LocalBackend, run_experiment
from sagin.experiments import size as study
from sagin.experiments.aggregate import aggregate
from sagin.experiments.records import export_runs, load_runs
from sagin.experiments.registry import expected_cost
from sagin.experiments.runfiles import read_evaluation
from sagin.experiments.size_points import (
    SIZES,
    parse_label,
    size_overrides,
)

EXP = EXPERIMENTS["sweep-size"]


def test_each_size_keeps_the_profiles_load_ratio():
    base = load_config("swarm20").scenario
    slots0 = base.gbs.capacity + base.abs.capacity + base.leo.count * base.leo.capacity
    assert (base.uav.count, slots0) == (20, 32)  # the paper's 20 UAVs over 32 slots
    for u in SIZES["swarm20"]:
        sc = load_config("swarm20", overrides=list(size_overrides("swarm20", u))).scenario
        slots = sc.gbs.capacity + sc.abs.capacity + sc.leo.count * sc.leo.capacity
        assert sc.uav.count == u and slots * 20 == 32 * u
        # nothing else moves: the same world, channel and training
        assert sc.channel == base.channel and sc.area == base.area and sc.seed == base.seed
    assert size_overrides("swarm20", 5)[1:] == (
        "scenario.gbs.capacity=2", "scenario.abs.capacity=2", "scenario.leo.capacity=2",
    )  # fmt: skip
    with pytest.raises(ValueError, match=r"scenario\.gbs\.capacity: 8 x 7 / 20 = 2\.8"):
        size_overrides("swarm20", 7)
    with pytest.raises(ValueError, match=r"scenario\.uav\.count"):
        size_overrides("swarm20", 0)


def test_arms_labels_and_costs():
    labels = [a.label for a in EXP.arms("swarm20")]
    assert labels[:2] == ["mappo-rbhr-ckm", "ao-joint-csi"]
    assert labels[2:] == [f"{m}:U{u}" for u in (5, 10, 30, 50)
                          for m in ("mappo-rbhr-ckm", "ao-joint-csi")]  # fmt: skip
    assert parse_label("ao-joint-csi:U30", "swarm20") == ("ao-joint-csi", 30)
    assert parse_label("mappo-rbhr-ckm", "swarm20") == ("mappo-rbhr-ckm", 20)
    assert parse_label("ao-joint-csi:R2xI3", "swarm20") is None
    costs = {s.label: expected_cost(s) for s in EXP.runs("swarm20", 1)}
    # training cost grows with U as measured (PERFORMANCE.md's scaling table)
    assert costs["mappo-rbhr-ckm:U5"] < costs["mappo-rbhr-ckm"] < costs["mappo-rbhr-ckm:U50"]
    assert costs["mappo-rbhr-ckm:U30"] == pytest.approx(1.0 + (2.48 - 1.0) / 3)
    with pytest.raises(ValueError, match="no arm"):
        EXP.runs("swarm20", 1, ("mappo-rbhr-ckm:U7",))


def test_only_the_base_run_of_the_transferred_method_flies_other_sizes():
    folders = ["evaluation", "evaluation-final"]
    (base,) = EXP.runs("swarm20", 1, ("mappo-rbhr-ckm",))
    extra = EXP.transfer_evaluations(base, folders)
    assert [f for f, _ in extra][:4] == [
        "evaluation-U5", "evaluation-final-U5", "evaluation-U10", "evaluation-final-U10",
    ]  # fmt: skip
    assert dict(extra)["evaluation-final-U50"] == size_overrides("swarm20", 50)
    (other,) = EXP.runs("swarm20", 1, ("mappo-rbhr-ckm:U5",))
    assert EXP.transfer_evaluations(other, folders) == []
    (compare,) = EXPERIMENTS["compare"].runs("swarm20", 1, ("mappo-rbhr-ckm",))
    assert EXPERIMENTS["compare"].transfer_evaluations(compare, folders) == []


def test_aggregation_compares_each_size(tmp_path):
    specs = [
        s._replace(eval_episodes=2)
        for s in EXP.runs("swarm20", 2, ("mappo-rbhr-ckm", "ao-joint-csi", "*:U10"))
    ]
    assert len(specs) == 8
    for s in specs:
        k = 1.0 + 0.01 * s.seed
        if s.label == "mappo-rbhr-ckm":
            fake_run(tmp_path, s, {
                "evaluation": [110.0 * k, 110.0 * k], "evaluation-final": [100.0 * k, 100.0 * k],
                "evaluation-U10": [99.0 * k, 99.0 * k], "evaluation-final-U10": [95.0 * k, 95.0],
            })  # fmt: skip
        elif s.label == "mappo-rbhr-ckm:U10":
            fake_run(tmp_path, s, {"evaluation": [105.0 * k, 105.0 * k],
                                    "evaluation-final": [100.0 * k, 100.0 * k]})  # fmt: skip
        elif s.label == "ao-joint-csi:U10":
            fake_run(tmp_path, s, {"evaluation": [80.0, 80.0]})
        # AO at U0 not run
    written = aggregate(EXP, tmp_path, specs, "swarm20")
    out = tmp_path / "results"
    assert {out / "size.csv", out / "size.md", out / "size.png"} <= set(written)
    rows = {int(r["num_uavs"]): r for r in csv.DictReader(open(out / "size.csv"))}
    assert sorted(rows) == [5, 10, 20, 30, 50]  # every size of the profile, run or not
    assert rows[50]["moved_final_seeds"] == "0"
    r10 = rows[10]
    assert r10["capacities"] == "4/4/4"
    assert float(r10["moved_selected_see_bpj"]) == pytest.approx(99.0 * 1.005)
    assert float(r10["at_u_final_see_bpj"]) == pytest.approx(100.0 * 1.005)
    # IQM (the middle two of four) of the U0 model's final SEE at U = 10 (95, 95, 95, 95.95)
    # over the U = 10 model's (100, 100, 101, 101)
    assert float(r10["moved_over_at_u"]) == pytest.approx(95.0 / 100.5)
    assert float(r10["at_u_over_ao"]) == pytest.approx(100.5 / 80.0)
    r20 = rows[20]
    assert r20["ao_seeds"] == "0" and r20["moved_final_see_bpj"] == r20["at_u_final_see_bpj"]
    md = (out / "size.md").read_text()
    assert "| 20 | profile | not run |" in md and "| 10 | 4/4/4 | 80 ± 0 (2) |" in md
    assert (out / "size.png").read_bytes()[:4] == b"\x89PNG"


def test_export_keeps_the_evaluations_at_other_sizes(tmp_path):
    spec = EXP.runs("swarm20", 1, ("mappo-rbhr-ckm",))[0]
    fake_run(tmp_path / "root", spec, {"evaluation": [1.0], "evaluation-final": [1.0],
                                        "evaluation-final-U50": [2.0]})  # fmt: skip
    export_runs(tmp_path / "root", tmp_path / "dest", [spec])
    copied = tmp_path / "dest" / spec.run_name / "evaluation-final-U50" / "evaluation.csv"
    assert list(read_evaluation(copied)) == [2.0]


# A coarse map and a 2-UAV, 2-mission training (test_experiments.py's TINY).
TINY = (
    "scenario.uav.count=2",
    "scenario.channel.num_realizations=2",
    "train.batch_size=40",
    "train.n_epochs=2",
    "train.episodes=2",
    "train.episodes_per_update=1",
    "ckm.spacing_m=50",
    "ckm.map_spacing_m=25",
)


def test_a_trained_run_flies_its_models_at_every_size(tmp_path, monkeypatch):
    """End to end on the quick profile: the base run (trained here with 2 UAVs) scores its
    selected and final models at U = 10 and 15 with the scaled capacities; the same model
    at U = 10 is not the one at U = 15 (the missions differ with the swarm)."""
    monkeypatch.setitem(SIZES, "quick", (10,))
    args = ("--eval-every", "1", "--eval-episodes", "1")
    specs = [
        s._replace(eval_episodes=1) for s in EXP.runs("quick", 1, ("mappo-rbhr-ckm",), TINY, args)
    ]
    report = run_experiment(EXP, specs, tmp_path, LocalBackend(0), "quick", progress=False)
    assert not report.failed, report.failed
    run = tmp_path / specs[0].run_name
    for folder in ("evaluation-U10", "evaluation-final-U10"):
        see = read_evaluation(run / folder / "evaluation.csv")
        assert see.shape == (1,) and np.isfinite(see).all() and see[0] > 0
    assert not (run / "evaluation-U15").exists()
    (rec,) = load_runs(tmp_path, specs)
    rows = {r["num_uavs"]: r for r in study.size_rows([rec], "quick")}
    assert rows[10]["moved_final_seeds"] == 1 and rows[10]["at_u_final_seeds"] == 0
