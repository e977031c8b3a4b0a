"""A changing swarm, ``sweep-churn``: the levels, the arms and their transfers, and the
ratios of the aggregation."""

from __future__ import annotations

import csv

import pytest
from runfake import fake_run

from sagin.config import load_config
from sagin.experiments import EXPERIMENTS
from sagin.experiments.aggregate import aggregate
from sagin.experiments.churn_points import (
    LEVELS,
    TRAINED_LEVEL,
    churn_overrides,
    level_of,
    parse_label,
    trained_label,
    transfers,
)

EXP = EXPERIMENTS["sweep-churn"]


def test_levels_are_valid_configurations_of_their_profile():
    for profile, levels in LEVELS.items():
        assert levels[0] == 0 and TRAINED_LEVEL[profile] in levels
        u = load_config(profile).scenario.uav.count
        for k in levels:
            m = load_config(profile, overrides=list(churn_overrides(k))).scenario.mission
            assert (m.late_joiners, m.early_leavers) == (k, k) and 2 * k <= u
    with pytest.raises(ValueError, match=r"late_joiners"):
        churn_overrides(-1)


def test_arms_labels_and_transfers():
    labels = [a.label for a in EXP.arms("swarm20")]
    assert labels == [
        "mappo-rbhr-ckm",
        "mappo-rbhr-ckm:churn4",
        "ao-joint-csi",
        "ao-joint-csi:churn2",
        "ao-joint-csi:churn4",
        "ao-joint-csi:churn8",
    ]
    assert parse_label("ao-joint-csi:churn8") == ("ao-joint-csi", 8)
    assert parse_label("ao-joint-csi:U10") is None and level_of("mappo-rbhr-ckm") == 0
    (spec,) = EXP.runs("swarm20", 1, ("mappo-rbhr-ckm:churn4",))
    assert spec.variant == "mappo-rbhr-ckm" and spec.kind == "learned"
    assert "scenario.mission.late_joiners=4" in spec.overrides
    # the whole-swarm model flies every other level; the churn-trained one every other too
    assert [s for s, _ in transfers("swarm20", "mappo-rbhr-ckm")] == ["churn2", "churn4", "churn8"]
    assert [s for s, _ in transfers("swarm20", trained_label("swarm20"))] == [
        "churn0",
        "churn2",
        "churn8",
    ]
    folders = [f for f, _ in EXP.transfer_evaluations(spec, ["evaluation", "evaluation-final"])]
    assert "evaluation-final-churn0" in folders and "evaluation-churn4" not in folders
    (ao,) = EXP.runs("swarm20", 1, ("ao-joint-csi:churn2",))
    assert EXP.transfer_evaluations(ao, ["evaluation"]) == []


def test_aggregation_reads_each_arm_at_each_level(tmp_path):
    specs = [s._replace(eval_episodes=2) for s in EXP.runs("swarm20", 2)]
    for s in specs:
        k = 1.0 + 0.01 * s.seed
        if s.kind == "ao":
            fake_run(tmp_path, s, {"evaluation": [80.0 - level_of(s.label)] * 2})
            continue
        base = 100.0 if s.label == "mappo-rbhr-ckm" else 95.0
        folders = {"evaluation": [base * k + 5] * 2, "evaluation-final": [base * k] * 2}
        for suffix, _ in transfers("swarm20", s.label):
            lvl = int(suffix.removeprefix("churn"))
            folders[f"evaluation-{suffix}"] = [(base - lvl) * k + 5] * 2
            folders[f"evaluation-final-{suffix}"] = [(base - lvl) * k] * 2
        fake_run(tmp_path, s, folders)
    written = aggregate(EXP, tmp_path, specs, "swarm20")
    out = tmp_path / "results"
    assert {out / "churn.csv", out / "churn.md"} <= set(written)
    rows = {int(r["level"]): r for r in csv.DictReader(open(out / "churn.csv"))}
    assert sorted(rows) == [0, 2, 4, 8]
    r0, r4, r8 = rows[0], rows[4], rows[8]
    assert float(r0["whole_final_see_bpj"]) == pytest.approx(100.0 * 1.005)  # its own run
    assert float(r4["trained_final_see_bpj"]) == pytest.approx(95.0 * 1.005)  # its own run
    assert float(r8["whole_final_see_bpj"]) == pytest.approx(92.0 * 1.005)  # a transfer
    assert float(r8["whole_selected_see_bpj"]) == pytest.approx(92.0 * 1.005 + 5)
    assert float(r8["trained_final_see_bpj"]) == pytest.approx(87.0 * 1.005)
    # IQM of (92, 92, 92.92, 92.92) over AO's 72
    assert float(r8["whole_over_ao"]) == pytest.approx(92.46 / 72.0)
    assert float(r8["whole_over_trained"]) == pytest.approx(92.46 / 87.435)
    md = (out / "churn.md").read_text()
    assert "| 8 |" in md and "whole / churn-trained" in md
