"""The channel-richness study ``sweep-channel``: arms, labels, static gain and aggregation
on tiny fake runs."""

from __future__ import annotations

import csv

import numpy as np
import pytest
from runfake import fake_run

from sagin.baselines.ao.policy import AO_VARIANTS
from sagin.config import load_config
from sagin.experiments import EXPERIMENTS
from sagin.experiments import channel as study
from sagin.experiments.aggregate import aggregate
from sagin.experiments.channel_points import ChannelPoint, channel_points, parse_label
from sagin.phy.scenario import build_scenario

EXP = EXPERIMENTS["sweep-channel"]


def test_arms_cover_every_point_with_both_pairs():
    arms = EXP.arms("swarm20")
    assert len(channel_points()) == 16 and len(arms) == 64
    labels = [a.label for a in arms]
    assert len(set(labels)) == 64
    assert labels[:2] == ["ao-joint-csi:L1:K0:D2", "ao-fpa-csi:L1:K0:D2"]
    assert "mappo-rbhr-csi-noma:L10:K10:D4" in labels
    by_label = {a.label: a for a in arms}
    default = by_label["ao-joint-csi:L3:K10:D4"]
    assert default.kind == "ao" and default.variant == "ao-joint-csi"
    cfg = load_config("swarm20", overrides=list(default.overrides))
    assert cfg == load_config("swarm20")  # the default point is the default configuration
    small = load_config("swarm20", overrides=list(by_label["ao-fpa-csi:L10:K0:D2"].overrides))
    assert (small.scenario.channel.num_paths, small.scenario.channel.rician_k_db) == (10, 0.0)
    assert small.scenario.ma.region_half_width_wavelengths == 2.0
    assert small.scenario.ma.max_shift_wavelengths == 1.75  # the outer shifts touch the edge
    learned = by_label["mappo-rbhr-csi-noma:L6:K0:D4"]
    assert learned.kind == "learned" and learned.variant == "mappo-rbhr-csi-noma"
    for a in arms:
        assert parse_label(a.label) == (a.variant, parse_label(a.label)[1])  # type: ignore[index]
    assert parse_label("ao-joint-csi:R2xI3") is None and parse_label("ao-joint-csi") is None


def test_only_patterns_pick_the_ao_arms():
    ao = EXP.runs("swarm20", 1, ("ao-*",))
    assert len(ao) == 32 and {s.kind for s in ao} == {"ao"}
    one = EXP.runs("swarm20", 1, ("ao-*:L10:K0:D4", "ao-joint-csi:L1:K0:D4"))
    assert [s.label for s in one] == [
        "ao-joint-csi:L1:K0:D4", "ao-joint-csi:L10:K0:D4", "ao-fpa-csi:L10:K0:D4",
    ]  # fmt: skip
    with pytest.raises(ValueError, match="no arm"):
        EXP.runs("swarm20", 1, ("greedy-*",))


def test_ao_joint_searches_per_antenna_at_every_number_of_paths():
    """AO-Joint's MA block moves each of the M antennas over the per-antenna grid whatever L:
    its environment takes per-antenna actions (2 + M columns), AO-FPA's none."""
    assert AO_VARIANTS["ao-joint-csi"].options.ma_mode == "antenna"
    assert AO_VARIANTS["ao-joint-csi"].ma and not AO_VARIANTS["ao-fpa-csi"].ma
    from sagin.env.swarm import SwarmEnv

    for n in (1, 10):
        cfg = load_config("quick", overrides=[f"scenario.channel.num_paths={n}",
                                              "scenario.uav.count=2"])  # fmt: skip
        env = SwarmEnv(cfg, AO_VARIANTS["ao-joint-csi"].options)
        m = cfg.scenario.ma.num_antennas
        assert len(env.layout.nvec) == 2 + m
        assert list(env.layout.nvec[2:]) == [env.layout.num_grid_points] * m


def test_static_gain_is_zero_for_one_path_and_positive_with_more(monkeypatch):
    """On the scenario itself: with L = 1 every position gains 0 dB (one plane wave), with
    L = 6 the best shift is at least the zero shift everywhere."""
    half = 0.25
    points = {p: p.overrides(half) for p in (ChannelPoint(1, 0.0, 4.0), ChannelPoint(6, 0.0, 4.0))}
    rows = study.static_gain_rows("quick", points, step_m=125.0, realizations=4)
    assert {r["bs"] for r in rows} == {"GBS", "ABS", "all"}
    for r in rows:
        assert r["positions"] == (25 if r["bs"] != "all" else 50)
        if r["num_paths"] == 1:
            assert abs(r["median_db"]) < 1e-9 and abs(r["q90_db"]) < 1e-9
        elif r["gain"] != "ergodic_map":  # the map's shift can lose ergodically
            assert r["q25_db"] >= 0.0 and r["q90_db"] > 0.0
    sc = build_scenario(load_config("quick").scenario)
    grid = study.position_grid_m(sc, 100.0)
    assert grid.shape == (36, 2) and grid.min() == 0.0 and grid.max() == 500.0


def test_aggregation_pairs_the_arms_per_point(tmp_path, monkeypatch):
    monkeypatch.setattr(study, "GRID_STEP_M", 250.0)  # 3 x 3 positions
    monkeypatch.setattr(study, "REALIZATIONS", 2)
    only = ("ao-*:L1:K0:D4", "ao-*:L10:K0:D4")
    specs = [s._replace(eval_episodes=2) for s in EXP.runs("swarm20", 1, only)]
    assert len(specs) == 4
    fake = {"ao-joint-csi:L1:K0:D4": [101.0, 204.0], "ao-fpa-csi:L1:K0:D4": [100.0, 200.0],
            "ao-joint-csi:L10:K0:D4": [110.0, 220.0]}  # fmt: skip
    for s in specs:
        if s.label in fake:
            fake_run(tmp_path, s, {"evaluation": fake[s.label]})
    written = aggregate(EXP, tmp_path, specs, "swarm20")
    out = tmp_path / "results"
    assert {out / "channel.csv", out / "channel.md", out / "static_gain.csv",
            out / "channel.png"} <= set(written)  # fmt: skip
    rows = list(csv.DictReader(open(out / "channel.csv")))
    assert [(r["num_paths"], r["with_ma"]) for r in rows] == [("1", "ao-joint-csi"),
                                                              ("10", "ao-joint-csi")]  # fmt: skip
    # paired per mission: +1 % and +2 %, mean 1.5 %, Student-t CI of two samples
    assert float(rows[0]["paired_gain_pct"]) == pytest.approx(1.5)
    assert float(rows[0]["paired_gain_ci95_pct"]) == pytest.approx(12.706 * 0.5, rel=1e-3)
    assert rows[0]["missions"] == "2" and rows[1]["missions"] == "0"  # AO-FPA at L = 10 not run
    md = (out / "channel.md").read_text()
    assert "+1.50 ± 6.35 |" in md and "not run" in md
    static = list(csv.DictReader(open(out / "static_gain.csv")))
    assert len(static) == 2 * 3 * 3  # 2 points x (GBS, ABS, all) x 3 gains
    assert all(abs(float(r["median_db"])) < 1e-9 for r in static if r["num_paths"] == "1")
    assert (out / "channel.png").read_bytes()[:4] == b"\x89PNG"
    assert np.isfinite(float(static[-1]["q90_db"]))
