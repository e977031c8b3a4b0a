"""The reward and critic claims under load, ``sweep-load``: every BS capacity set to C, the
arms at each load, and the paired ratios of the aggregation."""

from __future__ import annotations

import csv

import numpy as np
import pytest
from runfake import fake_run

from sagin.config import load_config
from sagin.experiments import EXPERIMENTS
from sagin.experiments.aggregate import aggregate
from sagin.experiments.load_points import LOADS, load_overrides, parse_label, slots

EXP = EXPERIMENTS["sweep-load"]


def test_a_load_sets_every_capacity_and_nothing_else():
    for profile, loads in LOADS.items():  # each profile's own load first
        sc = load_config(profile).scenario
        assert loads[0] == sc.gbs.capacity == sc.abs.capacity == sc.leo.capacity, profile
    base = load_config("swarm20").scenario
    sc = load_config("swarm20", overrides=list(load_overrides(4))).scenario
    assert (sc.gbs.capacity, sc.abs.capacity, sc.leo.capacity) == (4, 4, 4)
    assert sc.uav == base.uav and sc.channel == base.channel and sc.seed == base.seed
    # the heavy load of every profile offers fewer slots than the swarm has UAVs
    for profile, loads in LOADS.items():
        assert slots(profile, loads[-1]) < load_config(profile).scenario.uav.count
    assert (slots("swarm20", 8), slots("swarm20", 4)) == (32, 16)
    with pytest.raises(ValueError, match=r"scenario\.gbs\.capacity.*>= 1"):
        load_overrides(0)


def test_arms_and_labels():
    labels = [a.label for a in EXP.arms("swarm20")]
    methods = ["mappo-rbhr-csi", "mappo-rb-csi", "ippo-csi", "ao-joint-csi"]
    assert labels == [f"{m}:C{c}" for c in (8, 4) for m in methods]
    assert parse_label("mappo-rb-csi:C4") == ("mappo-rb-csi", 4)
    assert parse_label("ao-joint-csi:U10") is None and parse_label("ippo-csi") is None
    (spec,) = EXP.runs("swarm20", 1, ("ippo-csi:C4",))
    assert spec.variant == "ippo-csi" and spec.kind == "learned"
    assert "scenario.leo.capacity=4" in spec.overrides


def test_aggregation_pairs_the_claims_at_each_load(tmp_path):
    specs = [s._replace(eval_episodes=2) for s in EXP.runs("swarm20", 2, ("*:C4",))]
    assert len(specs) == 8
    level = {"mappo-rbhr-csi": 110.0, "mappo-rb-csi": 100.0, "ippo-csi": 88.0}
    for s in specs:
        k = 1.0 + 0.01 * s.seed
        if s.kind == "ao":
            fake_run(tmp_path, s, {"evaluation": [80.0, 80.0]})
        else:
            x = level[s.variant]
            fake_run(tmp_path, s, {"evaluation": [x * k + 5, x * k + 5],
                                    "evaluation-final": [x * k, x * k]})  # fmt: skip
    written = aggregate(EXP, tmp_path, specs, "swarm20")
    out = tmp_path / "results"
    assert {out / "load.csv", out / "load.md"} <= set(written)
    rows = {int(r["capacity"]): r for r in csv.DictReader(open(out / "load.csv"))}
    assert sorted(rows) == [4, 8]  # every load of the profile, run or not
    assert rows[8]["mappo-rbhr-csi_final_seeds"] == "0" and rows[8]["pair0_final"] == "nan"
    r4 = rows[4]
    assert r4["slots"] == "16"
    assert float(r4["mappo-rb-csi_final_see_bpj"]) == pytest.approx(100.0 * 1.005)
    assert float(r4["mappo-rb-csi_selected_see_bpj"]) == pytest.approx(100.0 * 1.005 + 5)
    # RBHR over RB on final models: IQM of (110, 110, 111.1, 111.1) over (100, 100, 101, 101)
    assert float(r4["pair0_final"]) == pytest.approx(110.55 / 100.5)
    assert float(r4["pair0_final_p"]) == pytest.approx(1.0)
    assert float(r4["pair1_final"]) == pytest.approx(110.55 / (88.0 * 1.005))
    # AO has one model: its selected SEE serves both comparisons
    assert float(r4["pair2_final"]) == pytest.approx(110.55 / 80.0)
    assert float(r4["pair2_selected"]) == pytest.approx(115.55 / 80.0)
    md = (out / "load.md").read_text()
    assert "| 4 | 16 |" in md and "| 8 | 32 | not run / not run |" in md
    assert "| 4 | hybrid reward (RBHR / RB) | 1.100 [" in md
    assert np.isfinite(float(r4["pair1_selected_p"]))


def test_a_seed_without_a_final_model_is_left_out_of_the_final_columns(tmp_path):
    """A learned seed that has no final evaluation adds nothing to the final columns (not its
    selected model's score); seeds on fewer missions are cut to the shared ones."""
    specs = [s._replace(eval_episodes=3) for s in EXP.runs("swarm20", 2, ("mappo-rbhr-csi:C4",))]
    fake_run(tmp_path, specs[0], {"evaluation": [120.0, 120.0, 120.0],
                                   "evaluation-final": [100.0, 100.0, 100.0]})  # fmt: skip
    fake_run(tmp_path, specs[1], {"evaluation": [130.0, 130.0]})  # no final model
    aggregate(EXP, tmp_path, specs, "swarm20")
    rows = {int(r["capacity"]): r for r in csv.DictReader(open(tmp_path / "results" / "load.csv"))}
    r4 = rows[4]
    assert r4["mappo-rbhr-csi_final_seeds"] == "1"
    assert float(r4["mappo-rbhr-csi_final_see_bpj"]) == pytest.approx(100.0)
    assert r4["mappo-rbhr-csi_selected_seeds"] == "2"
    assert float(r4["mappo-rbhr-csi_selected_see_bpj"]) == pytest.approx(125.0)  # 2 missions
