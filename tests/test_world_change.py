"""A map that ages: ``scenario.world_change`` moves scatterers after the map was measured.
The map keeps the world it was measured in, the true channel sees the changed one."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from sagin.ckm.map import map_key
from sagin.config import ConfigError, load_config
from sagin.phy import channel
from sagin.phy.scenario import build_scenario


def _scenario(*sets: str):
    return build_scenario(load_config("quick", overrides=list(sets)).scenario)


def test_an_unchanged_world_is_the_maps():
    sc = _scenario()
    assert sc.mapped_scatterers_m is sc.scatterers_m and sc.as_mapped() is sc
    assert not sc.scatterers_m.flags.writeable


def test_a_share_of_the_scatterers_is_redrawn_and_the_map_keeps_the_old_world():
    base = _scenario()
    aged = _scenario("scenario.world_change.moved_fraction=0.5")
    # 2 A2G stations x (L - 1 = 2) scatterers: half of 4 is 2
    moved = np.any(aged.scatterers_m != base.scatterers_m, axis=-1)
    assert moved.sum() == 2
    np.testing.assert_array_equal(aged.mapped_scatterers_m, base.scatterers_m)
    a, (lo, hi) = aged.config.area, aged.config.channel.scatterer_height_m
    new = aged.scatterers_m[moved]
    assert (new[:, 0] >= a.x_min_m).all() and (new[:, 0] <= a.x_max_m).all()
    assert (new[:, 2] >= lo).all() and (new[:, 2] <= hi).all()
    # the map's key is the measured world's: an aged scenario reuses the cached map
    assert map_key(aged) == map_key(base)
    remapped = _scenario(
        "scenario.world_change.moved_fraction=0.5", "scenario.world_change.remap=true"
    )
    np.testing.assert_array_equal(remapped.mapped_scatterers_m, aged.scatterers_m)
    assert map_key(remapped) != map_key(base)
    # another change seed moves other scatterers (or to other places)
    other = _scenario("scenario.world_change.moved_fraction=0.5", "scenario.world_change.seed=1")
    assert not np.array_equal(other.scatterers_m, aged.scatterers_m)


def test_a_displacement_moves_each_chosen_scatterer_exactly_that_far_horizontally():
    base = _scenario()
    aged = _scenario(
        "scenario.world_change.moved_fraction=1", "scenario.world_change.displacement_m=30"
    )
    step = aged.scatterers_m - base.scatterers_m
    np.testing.assert_allclose(np.hypot(step[..., 0], step[..., 1]), 30.0, rtol=1e-12)
    np.testing.assert_array_equal(step[..., 2], 0.0)


def test_the_true_channel_changes_and_the_mapped_world_is_the_old_one():
    base = _scenario()
    aged = _scenario(
        "scenario.world_change.moved_fraction=1", "scenario.world_change.displacement_m=50"
    )
    grid = np.array([[100.0, 100.0], [250.0, 400.0], [420.0, 80.0]])
    for bs in range(base.num_a2g):
        old = channel.a2g_paths(base, bs, grid)
        new = channel.a2g_paths(aged, bs, grid)
        mapped = channel.a2g_paths(aged.as_mapped(), bs, grid)
        # the direct path is the same (no scatterer on it), the scattered ones move
        np.testing.assert_array_equal(new.phase_length_m[..., 0], old.phase_length_m[..., 0])
        assert not np.allclose(new.phase_length_m[..., 1:], old.phase_length_m[..., 1:])
        np.testing.assert_array_equal(mapped.phase_length_m, old.phase_length_m)


@pytest.mark.parametrize(
    ("key", "value"),
    [
        ("moved_fraction", "1.5"),
        ("moved_fraction", "-0.1"),
        ("displacement_m", "-1"),
        ("seed", "-1"),
    ],
)
def test_bad_changes_are_refused_by_key(key, value):
    with pytest.raises(ConfigError, match=f"scenario.world_change.{key}"):
        load_config("quick", overrides=[f"scenario.world_change.{key}={value}"])


# ---------------------------------------------------------------------------- sweep-map-age


def test_map_age_arms_and_transfers():
    from sagin.experiments import EXPERIMENTS
    from sagin.experiments.age_points import Change, parse_label

    exp = EXPERIMENTS["sweep-map-age"]
    labels = [a.label for a in exp.arms("swarm20")]
    assert labels == ["mappo-rbhr-ckm", "mappo-rbhr-csi", "ao-joint-csi",
                      "ao-joint-csi:moved0.25", "ao-joint-csi:moved0.5",
                      "ao-joint-csi:moved0.75", "ao-joint-csi:moved1",
                      *(f"ao-joint-csi:blocked{n}w{w}" for n in (4, 8, 16, 32)
                        for w in (0, 1, 2))]  # fmt: skip
    for arm in exp.arms("swarm20"):
        cfg = load_config("swarm20", overrides=list(arm.overrides))  # each a valid one
        build_scenario(cfg.scenario)  # the blockers fit the area
    assert parse_label("ao-joint-csi:moved0.75") == ("ao-joint-csi", Change("moved", 0.75))
    assert parse_label("ao-joint-csi:blocked8w1") == ("ao-joint-csi", Change("blocked", 8.0, 1))
    assert parse_label("ao-joint-csi:blocked8") == ("ao-joint-csi", Change("blocked", 8.0, 0))
    assert parse_label("mappo-rbhr-ckm") == ("mappo-rbhr-ckm", None)
    assert parse_label("ao-joint-csi:L3") is None
    ckm, csi, ao = exp.runs("swarm20", 1)[:3]
    extra = dict(exp.transfer_evaluations(ckm, ["evaluation-final"]))
    assert extra["evaluation-final-moved0.5"] == (
        "scenario.world_change.moved_fraction=0.5", "scenario.world_change.seed=0",
    )  # fmt: skip
    assert extra["evaluation-final-moved0.5-remap"][-1] == "scenario.world_change.remap=true"
    assert extra["evaluation-final-moved1-refresh"] == (
        "scenario.world_change.moved_fraction=1", "scenario.world_change.seed=0",
        "ckm.refresh.samples_per_slot=2",
        "ckm.refresh.change_threshold=3", "ckm.refresh.prior_weight=0.1",
    )  # fmt: skip
    assert extra["evaluation-final-blocked8w0-remap"] == (
        "scenario.world_change.new_blockers=8", "scenario.world_change.seed=0",
        "scenario.world_change.remap=true",
    )  # fmt: skip
    assert extra["evaluation-final-blocked8w2"] == (
        "scenario.world_change.new_blockers=8", "scenario.world_change.seed=2",
    )  # fmt: skip
    assert extra["evaluation-final-perfect"] == ("ckm.perfect=true",)
    assert extra["evaluation-final-blocked8w1-perfect"] == (
        "scenario.world_change.new_blockers=8", "scenario.world_change.seed=1", "ckm.perfect=true",
    )  # fmt: skip
    # the CKM arm: aged, remapped, refreshed and on a map without error in each changed
    # world, and without error in its own; the CSI arm: each changed world
    assert len(extra) == 1 + 4 * 16
    assert len(exp.transfer_evaluations(csi, ["evaluation-final"])) == 16
    assert exp.transfer_evaluations(ckm, ["evaluation"]) == []  # the final models fly them
    # an experiment-wide seed of the change cannot turn world 0 into another world
    ckm_set = exp.runs("swarm20", 1, extra_overrides=("scenario.world_change.seed=5",))[0]
    w0 = dict(exp.transfer_evaluations(ckm_set, ["evaluation-final"]))[
        "evaluation-final-blocked8w0"
    ]
    cfg = load_config("swarm20", overrides=[*ckm_set.overrides, *w0])
    assert cfg.scenario.world_change.seed == 0
    assert exp.transfer_evaluations(ao, ["evaluation"]) == []


def test_map_age_aggregation(tmp_path):
    import csv
    import json
    import re

    from sagin.experiments import EXPERIMENTS
    from sagin.experiments.aggregate import aggregate

    exp = EXPERIMENTS["sweep-map-age"]
    specs = [s._replace(eval_episodes=2) for s in exp.runs("swarm20", 1)]

    def write(folder, see):
        folder.mkdir(parents=True, exist_ok=True)
        with open(folder / "evaluation.csv", "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["policy", "seed", "see_bpj", "secrecy_bits", "energy_j", "arrival_error_m"])
            for k, x in enumerate(see):
                w.writerow(["p", 20_000 + k, x, 1.0, 1.0, 0.0])

    import yaml

    from sagin.config import to_dict
    from sagin.phy.blockage import shadowed_share

    flown = load_config("swarm20", overrides=["scenario.uav.altitude_m=150"])  # the run's own
    for s in specs:
        run = tmp_path / s.run_name
        if s.label == "mappo-rbhr-ckm":
            for f in ("evaluation", "evaluation-final"):
                write(run / f, [100.0, 100.0])
            (run / "config.yaml").write_text(yaml.safe_dump(to_dict(flown)))
            write(run / "evaluation-final-moved0.5", [90.0, 90.0])
            write(run / "evaluation-final-moved0.5-remap", [99.0, 99.0])
            write(run / "evaluation-final-moved0.5-refresh", [96.0, 96.0])
            write(run / "evaluation-final-moved0.5-perfect", [92.0, 92.0])
            write(run / "evaluation-final-perfect", [101.0, 101.0])
            acq = {"acquisitions_per_mission": [80, 78], "samples_per_slot": 2}
            (run / "evaluation-final-moved0.5-refresh" / "refresh.json").write_text(json.dumps(acq))
            for w, aged in enumerate((70.0, 60.0, 95.0)):  # 8 blockers in each of 3 worlds
                write(run / f"evaluation-final-blocked8w{w}", [aged, aged])
                write(run / f"evaluation-final-blocked8w{w}-remap", [95.0, 95.0])
            write(run / "evaluation-final-blocked4w0", [90.0, 90.0])  # one world of three
        elif s.label == "ao-joint-csi:moved0.5":
            write(run / "evaluation", [80.0, 80.0])
            (run / "counters.json").write_text(json.dumps({"acquisitions_per_mission": 8000.0}))
        elif s.label.startswith("ao-joint-csi:blocked8w"):
            write(run / "evaluation", [75.0, 75.0])
        else:
            continue
        (run / "done.json").write_text(json.dumps({"spec": s._asdict(), "wall_s": 1.0}))
    aggregate(exp, tmp_path, specs, "swarm20")
    out = tmp_path / "results"
    rows = {r["change"]: r for r in csv.DictReader(open(out / "map_age.csv"))}
    blocked = [x for n in (4, 8, 16, 32) for x in (*(f"blocked{n}w{w}" for w in (0, 1, 2)),
                                                   f"blocked{n}")]  # fmt: skip
    assert list(rows) == ["none", "moved0.25", "moved0.5", "moved0.75", "moved1", *blocked]
    pooled, one = rows["blocked8"], rows["blocked8w1"]
    assert pooled["world"] == "all" and one["world"] == "1" and pooled["new_blockers"] == "8"
    assert pooled["moved_fraction"] == "0.0"
    assert float(one["aged_over_remapped"]) == pytest.approx(60.0 / 95.0)
    # pooled over the 3 worlds' missions (70, 70, 60, 60, 95, 95): its IQM drops one of each
    # end (60, 70, 70, 95), its mean all six
    assert float(pooled["aged_over_remapped"]) == pytest.approx(73.75 / 95.0)
    assert float(pooled["aged_over_ao"]) == pytest.approx(73.75 / 75.0)
    assert float(pooled["ckm_aged_see_bpj"]) == pytest.approx(75.0)
    assert pooled["ckm_aged_seeds"] == "1"
    # the shadowed share: nested blockers, the pooled row the mean of its worlds'
    share = [float(rows[f"blocked8w{w}"]["shadowed_share"]) for w in (0, 1, 2)]
    assert float(pooled["shadowed_share"]) == pytest.approx(np.mean(share))
    assert 0 < float(rows["blocked4w1"]["shadowed_share"]) <= share[1] < 1
    assert float(rows["moved0.5"]["shadowed_share"]) == 0.0
    # read from the runs' configuration (flown at 150 m), the change's overrides on top
    changed = load_config("swarm20", overrides=["scenario.uav.altitude_m=150",
                                                "scenario.world_change.new_blockers=8",
                                                "scenario.world_change.seed=1"])  # fmt: skip
    want = float(np.mean(shadowed_share(changed.scenario)))
    assert float(one["shadowed_share"]) == pytest.approx(want)
    at_100 = load_config("swarm20", overrides=["scenario.world_change.new_blockers=8",
                                               "scenario.world_change.seed=1"])  # fmt: skip
    assert want != pytest.approx(float(np.mean(shadowed_share(at_100.scenario))))
    # a level with one world of three run is not pooled
    assert rows["blocked4"]["ckm_aged_seeds"] == "0" and rows["blocked4w0"]["ckm_aged_seeds"] == "1"
    half = rows["moved0.5"]
    assert float(half["aged_over_remapped"]) == pytest.approx(90.0 / 99.0)
    assert float(half["aged_over_ao"]) == pytest.approx(90.0 / 80.0)
    assert half["csi_seeds"] == "0" and rows["none"]["ckm_aged_see_bpj"] == "100.0"
    assert float(half["recovered"]) == pytest.approx(6.0 / 9.0)  # (96 - 90) / (99 - 90)
    assert float(half["recovered_of_perfect"]) == pytest.approx(6.0 / 2.0)  # / (92 - 90)
    assert float(half["aged_over_perfect"]) == pytest.approx(90.0 / 92.0)
    assert rows["none"]["ckm_perfect_see_bpj"] == "101.0"
    assert float(half["refresh_acquisitions_per_mission"]) == 79.0
    md = (out / "map_age.md").read_text()
    assert "| 50% moved | 0% | 80 (1) | not run | 90 (1) | 99 (1) | 96 (1) | 92 (1) | 0.909" in md
    assert "| 67% / 300% | 79 (8,000: 0.99%) |" in md
    pct = r"\| [0-9]+% \|"  # the shadowed share
    assert re.search(r"\| 8 new blockers " + pct + r" 75 \(1\) \| not run \| 75 \(1\) \| 95 \(1\) "
                     r"\| not run \| not run \| 0\.776", md)  # fmt: skip
    assert re.search(r"\| 8 new blockers, world 1 " + pct + r" 75 \(1\) \| 60 \(1\) \| 95 \(1\) "
                     r"\| not run \| not run \| 0\.632", md)  # fmt: skip
    for png in ("map_age.png", "map_age_blockers.png"):
        assert (out / png).read_bytes()[:4] == b"\x89PNG"


# ---------------------------------------------------------------------------- online refresh


def _old_world_map(scenario):
    """True features of ``scenario``'s mapped world on a 20 m grid (the map's only error is
    the spline between nodes), keyed as the map of that world."""
    from sagin.ckm.features import path_features
    from sagin.ckm.kriging import VariogramFit
    from sagin.ckm.map import ChannelKnowledgeMap

    g = np.linspace(0.0, 500.0, 26)
    pts = np.stack(np.meshgrid(g, g), -1)
    old = scenario.as_mapped()
    feats = np.stack([np.moveaxis(path_features(channel.a2g_paths(old, b, pts)), -1, 0)
                      for b in range(old.num_a2g)])  # fmt: skip
    fits = tuple(tuple(VariogramFit("constant", (0.0,), 0.0) for _ in range(feats.shape[1]))
                 for _ in range(old.num_a2g))  # fmt: skip
    return ChannelKnowledgeMap(g, g, feats, old.config.channel.num_paths, map_key(old), "t", fits)


def test_residual_field_is_the_shrunk_kernel_average():
    from sagin.ckm.refresh import residual_field

    samples = np.array([[0.0, 0.0], [30.0, 0.0]])
    residuals = np.array([[2.0], [4.0]])
    q = np.array([[0.0, 0.0], [1e4, 0.0]])
    r = residual_field(q, samples, residuals, bandwidth_m=30.0, prior_weight=0.5)
    w = np.exp(-0.5)  # the second sample is one bandwidth away
    np.testing.assert_allclose(r[0, 0], (2.0 + 4.0 * w) / (0.5 + 1.0 + w))
    assert r[1, 0] == 0.0  # far from every measurement: the map


def test_a_measured_position_is_predicted_as_measured_and_counted():
    from sagin.ckm.csi import CKMCSI, PerfectCSI
    from sagin.ckm.refresh import RefreshedCKMCSI

    cfg = load_config("quick", overrides=[
        "scenario.world_change.moved_fraction=1", "scenario.world_change.displacement_m=60",
        "ckm.gain_noise_db=0", "ckm.fraction_noise=0", "ckm.length_noise_m=0",
        "ckm.direction_noise=0", "ckm.refresh.samples_per_slot=2",
        "ckm.refresh.prior_weight=1e-9", "ckm.refresh.bandwidth_m=20",
    ])  # fmt: skip
    sc = build_scenario(cfg.scenario)
    ckm = _old_world_map(sc)
    fresh, plain = RefreshedCKMCSI(sc, ckm, cfg.ckm), CKMCSI(sc, ckm)
    pos = np.array([[120.0, 130.0], [300.0, 260.0], [60.0, 440.0], [480.0, 20.0], [250.0, 250.0]])
    before = fresh.paths(0, pos)
    np.testing.assert_array_equal(before.power, plain.paths(0, pos).power)  # nothing measured
    links = np.array([0, 0, 1, -1, 2])  # UAV 3 unserved, UAV 4 on a satellite
    truth = PerfectCSI(sc)
    assert fresh.measure(pos, links, truth) == 2
    assert fresh.total_acquisitions == 2 and truth.total_acquisitions == 0
    assert set(np.flatnonzero(fresh.acquisitions)) <= {0, 1, 2}
    for b in (0, 1):
        for u in np.flatnonzero(fresh.acquisitions):
            if links[u] != b:
                continue
            got, true = fresh.paths(b, pos[u : u + 1]), channel.a2g_paths(sc, b, pos[u : u + 1])
            np.testing.assert_allclose(got.power, true.power, rtol=1e-6)
            excess = got.phase_length_m - got.phase_length_m[..., :1]  # the map keeps d_l - d_1
            np.testing.assert_allclose(excess, true.phase_length_m - true.phase_length_m[..., :1],
                                       atol=1e-6)  # fmt: skip
    # a position far from every measurement keeps the map's prediction
    far = np.array([[480.0, 480.0]])
    if np.min(np.hypot(*(pos[fresh.acquisitions > 0] - far).T)) > 300:
        np.testing.assert_allclose(fresh.paths(0, far).power, plain.paths(0, far).power)
    fresh.reset_counters()
    assert fresh.total_acquisitions == 0 and fresh.measurements == 2  # the samples stay


def test_an_env_with_the_refresh_counts_its_measurements_per_mission(tmp_path):
    from sagin.ckm.refresh import RefreshedCKMCSI
    from sagin.env.swarm import SwarmEnv
    from sagin.variants import get_variant

    cfg = load_config("quick", overrides=[
        "scenario.uav.count=3", "scenario.channel.num_realizations=2", "ckm.spacing_m=50",
        "ckm.map_spacing_m=25", f"ckm.cache_dir={tmp_path}", "ckm.refresh.samples_per_slot=1",
        "scenario.world_change.moved_fraction=0.5",
    ])  # fmt: skip
    variant = get_variant("mappo-rbhr-ckm")
    env = SwarmEnv(cfg, variant.env_options(cfg, true_metrics=True))
    assert isinstance(env.csi, RefreshedCKMCSI)
    rng = np.random.default_rng(0)
    for mission in range(2):
        env.reset(seed=20_000 + mission)
        done = False
        while not done:
            cuts = np.cumsum(env.layout.nvec)[:-1]
            acts = np.stack([[rng.choice(np.flatnonzero(m)) for m in np.split(row, cuts)]
                             for row in env.action_masks()])  # fmt: skip
            _, _, _, done, info = env.step(acts)
        per_mission = info["episode"]["csi_acquisitions"]
        assert 0 < per_mission <= env.num_slots  # at most one per slot, reset per mission
    assert env.csi.measurements >= per_mission


def test_the_surprise_is_the_gap_between_achieved_and_predicted_link_rates():
    from sagin.ckm.refresh import rate_surprise
    from sagin.phy.link import SlotRates

    zero = np.zeros((2, 3))
    predicted = SlotRates(zero, np.array([[1.0, 3.0, 0.0], [3.0, 3.0, 0.0]]), zero)
    achieved = SlotRates(zero, np.array([[1.0, 0.0, 0.0], [3.0, 1.0, 0.0]]), zero)
    # UAV 0: the same; UAV 1: log2(4) against (log2(1) + log2(2)) / 2 = 0.5; UAV 2 unserved
    np.testing.assert_allclose(rate_surprise(predicted, achieved), [0.0, 1.5, 0.0])
    assert rate_surprise(predicted, predicted) is None  # no achieved rates this slot


def test_surprise_selection_measures_the_served_uavs_the_map_got_most_wrong():
    from sagin.ckm.csi import PerfectCSI
    from sagin.ckm.refresh import RefreshedCKMCSI

    cfg = load_config("quick", overrides=[
        "scenario.world_change.new_blockers=4", "ckm.refresh.samples_per_slot=2",
        "ckm.refresh.selection=surprise",
    ])  # fmt: skip
    sc = build_scenario(cfg.scenario)
    fresh = RefreshedCKMCSI(sc, _old_world_map(sc), cfg.ckm)
    pos = np.array([[120.0, 130.0], [300.0, 260.0], [60.0, 440.0], [480.0, 20.0], [250.0, 200.0]])
    links = np.array([0, 0, 1, -1, 2])  # UAV 3 unserved, UAV 4 on a satellite
    surprise = np.array([0.1, 0.7, 0.4, 9.0, 9.0])  # the largest are not on an A2G link
    assert fresh.measure(pos, links, PerfectCSI(sc), surprise) == 2
    np.testing.assert_array_equal(fresh.acquisitions, [0, 1, 1, 0, 0])
    with pytest.raises(ValueError, match="selection"):
        fresh.measure(pos, links, PerfectCSI(sc))
    with pytest.raises(ConfigError, match=r"ckm\.refresh\.selection"):
        load_config("quick", overrides=["ckm.refresh.selection=best"])


def test_an_env_choosing_by_surprise_reads_the_achieved_rates_even_without_true_metrics(
    tmp_path, monkeypatch
):
    from sagin.ckm.refresh import RefreshedCKMCSI
    from sagin.env.swarm import SwarmEnv
    from sagin.variants import get_variant

    cfg = load_config("quick", overrides=[
        "scenario.uav.count=3", "scenario.channel.num_realizations=2", "ckm.spacing_m=50",
        "ckm.map_spacing_m=25", f"ckm.cache_dir={tmp_path}", "ckm.refresh.samples_per_slot=1",
        "ckm.refresh.selection=surprise", "scenario.world_change.new_blockers=4",
    ])  # fmt: skip
    env = SwarmEnv(cfg, get_variant("mappo-rbhr-ckm").env_options(cfg, true_metrics=False))
    assert isinstance(env.csi, RefreshedCKMCSI)
    seen = []
    measure = env.csi.measure
    monkeypatch.setattr(env.csi, "measure", lambda *a, **k: seen.append(a[3]) or measure(*a, **k))
    env.reset(seed=20_000)
    cuts = np.cumsum(env.layout.nvec)[:-1]
    rng = np.random.default_rng(0)
    for _ in range(3):
        acts = np.stack([[rng.choice(np.flatnonzero(m)) for m in np.split(row, cuts)]
                         for row in env.action_masks()])  # fmt: skip
        env.step(acts)
    assert len(seen) == 3 and all(s is not None and s.shape == (3,) for s in seen)


def test_the_change_test_keeps_a_blocked_path_and_drops_the_noise():
    from sagin.ckm.csi import PerfectCSI
    from sagin.ckm.refresh import RefreshedCKMCSI
    from sagin.phy.blockage import direct_path_blocked

    cfg = load_config("quick", overrides=[
        "scenario.world_change.new_blockers=8", "ckm.refresh.samples_per_slot=2",
        "ckm.refresh.change_threshold=3",
    ])  # fmt: skip
    sc = build_scenario(cfg.scenario)
    g = np.linspace(10.0, 490.0, 25)
    grid = np.stack(np.meshgrid(g, g), -1).reshape(-1, 2)
    shadow = direct_path_blocked(sc.uav_positions_3d(grid), sc.a2g_positions_m[0], sc.blockers_m)
    drop_db = 10 * np.log10(channel.a2g_paths(sc, 0, grid).power.sum(-1)
                            / channel.a2g_paths(sc.as_mapped(), 0, grid).power.sum(-1))  # fmt: skip
    np.testing.assert_array_equal(drop_db[~shadow], 0.0)
    deepest = np.argmin(np.where(shadow, drop_db, 0.0))
    pos = np.stack([grid[deepest], grid[~shadow][0]])  # deep in a shadow of the GBS; clear
    fresh = RefreshedCKMCSI(sc, _old_world_map(sc), cfg.ckm)
    assert fresh.measure(pos, np.array([0, 0]), PerfectCSI(sc)) == 2
    gain = fresh._residuals[0][:, 0]  # the total gain [dB], the first feature
    np.testing.assert_allclose(gain[0], drop_db[deepest], atol=4 * cfg.ckm.gain_noise_db)
    assert gain[0] < -3 * cfg.ckm.gain_noise_db  # kept: a change
    assert gain[1] == 0.0  # within the noise band: dropped
    with pytest.raises(ConfigError, match=r"ckm\.refresh\.change_threshold"):
        load_config("quick", overrides=["ckm.refresh.change_threshold=-1"])


def test_the_nearest_residual_is_piecewise_constant_within_its_radius():
    from sagin.ckm.refresh import nearest_residual

    samples = np.array([[0.0, 0.0], [40.0, 0.0]])
    residuals = np.array([[-10.0, 1.0], [0.0, 2.0]])
    q = np.array([[19.0, 0.0], [21.0, 0.0], [0.0, 25.0], [0.0, 31.0]])
    r = nearest_residual(q, samples, residuals, radius_m=30.0)
    # either side of the two samples' bisector at x = 20 m; within 30 m of (0, 0); beyond it
    np.testing.assert_array_equal(r, [[-10.0, 1.0], [0.0, 2.0], [-10.0, 1.0], [0.0, 0.0]])


def _refresh_cfg(*sets: str):
    return load_config("quick", overrides=[
        "scenario.world_change.new_blockers=8", "ckm.refresh.samples_per_slot=2", *sets,
    ])  # fmt: skip


def test_any_link_may_be_measured_by_a_uav_in_the_air_and_each_is_an_acquisition():
    from sagin.ckm.csi import PerfectCSI
    from sagin.ckm.refresh import RefreshedCKMCSI

    cfg = _refresh_cfg("ckm.refresh.links=any", "ckm.refresh.samples_per_slot=6")
    sc = build_scenario(cfg.scenario)
    fresh = RefreshedCKMCSI(sc, _old_world_map(sc), cfg.ckm)
    pos = np.array([[120.0, 130.0], [300.0, 260.0], [60.0, 440.0], [480.0, 20.0], [250.0, 200.0]])
    links = np.array([-1, -1, -1, 2, 2])  # nobody on an A2G link
    in_air = np.array([True, True, True, False, True])  # UAV 3 on the ground
    # 4 UAVs in the air x 2 A2G BSs = 8 candidates, 6 measured
    assert fresh.measure(pos, links, PerfectCSI(sc), in_air=in_air) == 6
    assert fresh.acquisitions[3] == 0 and fresh.acquisitions.sum() == 6
    assert fresh.acquisitions.max() <= 2  # a UAV measures each A2G BS at most once a slot
    assert fresh.kept(0) + fresh.kept(1) == 6
    # serving links only (the default): nobody is served by an A2G BS, nothing to measure
    plain = RefreshedCKMCSI(sc, _old_world_map(sc), _refresh_cfg().ckm)
    assert plain.measure(pos, links, PerfectCSI(sc), in_air=in_air) == 0


def test_coverage_selection_measures_where_that_bs_has_measured_least():
    from sagin.ckm.csi import PerfectCSI
    from sagin.ckm.refresh import RefreshedCKMCSI

    cfg = _refresh_cfg("ckm.refresh.links=any", "ckm.refresh.selection=coverage",
                       "ckm.refresh.samples_per_slot=1")  # fmt: skip
    sc = build_scenario(cfg.scenario)
    fresh = RefreshedCKMCSI(sc, _old_world_map(sc), cfg.ckm)
    truth = PerfectCSI(sc)
    here = np.array([[100.0, 100.0]])
    assert fresh.measure(here, np.array([-1]), truth) == 1  # one of the two BSs, at random
    first = 0 if fresh.kept(0) else 1
    assert fresh.coverage(first, here)[0] == pytest.approx(1.0)  # a sample right here
    assert fresh.measure(here, np.array([-1]), truth) == 1  # the other BS now: none there
    assert fresh.kept(0) == fresh.kept(1) == 1
    # two UAVs side by side and one far away, both BSs covered at the pair: the far one
    # (two measurements a slot now: a copy of the source with its samples)
    pos = np.array([[100.0, 100.0], [101.0, 100.0], [400.0, 400.0]])
    cfg2 = _refresh_cfg("ckm.refresh.links=any", "ckm.refresh.selection=coverage")
    fresh2 = RefreshedCKMCSI(sc, _old_world_map(sc), cfg2.ckm)
    fresh2._samples = [s.copy() for s in fresh._samples]
    fresh2._residuals = [r.copy() for r in fresh._residuals]
    assert fresh2.measure(pos, np.array([-1, -1, -1]), truth) == 2
    np.testing.assert_array_equal(fresh2.acquisitions[:3], [0, 0, 2])  # both BSs, far away


def test_a_nearest_estimator_predicts_a_measured_position_as_measured():
    from sagin.ckm.csi import PerfectCSI
    from sagin.ckm.refresh import RefreshedCKMCSI

    noise = ["ckm.gain_noise_db=0", "ckm.fraction_noise=0", "ckm.length_noise_m=0",
             "ckm.direction_noise=0"]  # fmt: skip
    cfg = _refresh_cfg("ckm.refresh.estimator=nearest", "ckm.refresh.bandwidth_m=10", *noise)
    sc = build_scenario(cfg.scenario)
    fresh = RefreshedCKMCSI(sc, _old_world_map(sc), cfg.ckm)
    pos = np.array([[120.0, 130.0], [300.0, 260.0]])
    assert fresh.measure(pos, np.array([0, 0]), PerfectCSI(sc)) == 2
    got, want = fresh.paths(0, pos), channel.a2g_paths(sc, 0, pos)
    np.testing.assert_allclose(got.power, want.power, rtol=1e-6)
    away = pos + np.array([[11.0, 0.0], [0.0, 11.0]])  # beyond the radius: the map's prediction
    np.testing.assert_allclose(fresh.paths(0, away).power,
                               _old_world_map(sc).paths(0, away).power)  # fmt: skip


def test_a_shadow_is_cast_outward_along_the_ray_and_a_clear_path_inward():
    from sagin.ckm.refresh import shadow_factor

    bs = np.array([0.0, 0.0])
    dark = np.array([[200.0, 0.0]])  # a measured shadow, 20 dB down, 200 m out on the x axis
    f = shadow_factor(np.array([[300.0, 0.0], [100.0, 0.0], [200.0, 100.0], [450.0, 0.0]]),
                      bs, dark, np.array([-20.0]), 6.0, 25.0, 0.1)  # fmt: skip
    p = 1.0 / 1.1  # one measurement of full weight against the map's prior 0.1
    assert f[0] == pytest.approx(1 - p + p * 0.01)  # beyond it on its ray: in its shadow
    assert f[3] == pytest.approx(f[0])  # however far
    assert f[1] == pytest.approx(1.0, abs=1e-2)  # 100 m before it: the ray is not shadowed
    assert f[2] == pytest.approx(1.0, abs=1e-2)  # beside it (26.6 deg off a 7.1 deg wedge)
    # a clear measurement clears the ray before it, and says nothing beyond it
    clear = shadow_factor(np.array([[300.0, 0.0]]), bs, np.array([[200.0, 0.0], [400.0, 0.0]]),
                          np.array([-20.0, -0.3]), 6.0, 25.0, 0.1)  # fmt: skip
    assert clear[0] == pytest.approx(1 - 1 / 2.1 + 0.01 / 2.1)  # one vote each, and the map's
    beyond = shadow_factor(np.array([[300.0, 0.0]]), bs, np.array([[100.0, 0.0]]),
                           np.array([-0.3]), 6.0, 25.0, 0.1)  # fmt: skip
    assert beyond[0] == 1.0  # no shadow measured
    # a loss within the threshold is no shadow; nothing measured leaves the map
    assert shadow_factor(np.array([[300.0, 0.0]]), bs, dark, np.array([-5.0]), 6.0, 25.0,
                         0.1)[0] == 1.0  # fmt: skip
    np.testing.assert_array_equal(
        shadow_factor(np.ones((3, 2)), bs, np.empty((0, 2)), np.empty(0), 6.0, 25.0, 0.1), 1.0
    )


def test_the_shadow_refresh_finds_the_new_buildings_shadows():
    """Measured on the true channel of a world with 16 new blockers, 400 random measurements
    of the GBS's link (80 slots of 5 UAVs): the shadow refresh places most of the area
    correctly in or out of a shadow, where the aged map places every shadowed point wrong."""
    from sagin.ckm.csi import PerfectCSI
    from sagin.ckm.refresh import RefreshedCKMCSI
    from sagin.phy.blockage import direct_path_blocked

    cfg = _refresh_cfg("scenario.world_change.new_blockers=16", "ckm.refresh.estimator=shadow",
                       "ckm.refresh.prior_weight=0.1", "ckm.refresh.samples_per_slot=5",
                       "ckm.refresh.memory=5000")  # fmt: skip
    sc = build_scenario(cfg.scenario)
    fresh = RefreshedCKMCSI(sc, _old_world_map(sc), cfg.ckm)
    rng = np.random.default_rng(3)
    for _ in range(80):  # 80 slots of the 5 UAVs, served by the GBS at random places
        fresh.measure(rng.uniform(0.0, 500.0, (5, 2)), np.zeros(5, int), PerfectCSI(sc))
    assert fresh.kept(0) == 400 and fresh.total_acquisitions == 400
    g = np.linspace(5.0, 495.0, 50)
    grid = np.stack(np.meshgrid(g, g), -1).reshape(-1, 2)
    truth = direct_path_blocked(sc.uav_positions_3d(grid), sc.a2g_positions_m[0], sc.blockers_m)
    assert 0.1 < truth.mean() < 0.9  # a world with shadows and clear ground
    old = _old_world_map(sc).paths(0, grid).power[:, 0]
    predicted = fresh.paths(0, grid).power[:, 0] / old < 10 ** (-3 / 10)  # 3 dB or more down
    assert (predicted == truth).mean() > 0.9  # 0.94; the aged map's 0.49 (every shadow missed)
    assert predicted[truth].mean() > 0.9  # shadows found (0.97)
    assert predicted[~truth].mean() < 0.15  # and few false ones (0.09)


@pytest.mark.parametrize(
    ("sets", "key"),
    [
        (["ckm.refresh.links=all"], "links"),
        (["ckm.refresh.estimator=median"], "estimator"),
        (["ckm.refresh.links=any", "ckm.refresh.selection=surprise"], "selection"),
        # the nearest estimator has no prior to shrink to: a prior_weight would be ignored
        (["ckm.refresh.estimator=nearest", "ckm.refresh.prior_weight=0.1"], "prior_weight"),
        (["ckm.refresh.shadow_threshold_db=3"], "shadow_threshold_db"),  # not the shadow's
        (
            ["ckm.refresh.estimator=shadow", "ckm.refresh.shadow_threshold_db=0"],
            "shadow_threshold_db",
        ),
        (["ckm.refresh.estimator=shadow", "ckm.refresh.change_threshold=3"], "change_threshold"),
    ],
)
def test_bad_refresh_options_are_refused_by_key(sets, key):
    with pytest.raises(ConfigError, match=rf"ckm\.refresh\.{key}"):
        load_config("quick", overrides=sets)


def test_a_map_without_error_reads_the_true_channel_at_no_acquisition(tmp_path):
    from sagin.ckm.csi import PerfectCSI, PerfectMapCSI
    from sagin.ckm.map import ckm_hash
    from sagin.env.swarm import SwarmEnv
    from sagin.variants import get_variant

    cfg = load_config("quick", overrides=[
        "scenario.uav.count=3", "scenario.channel.num_realizations=2",
        "scenario.world_change.new_blockers=8", "ckm.perfect=true", f"ckm.cache_dir={tmp_path}",
    ])  # fmt: skip
    env = SwarmEnv(cfg, get_variant("mappo-rbhr-ckm").env_options(cfg, true_metrics=True))
    assert isinstance(env.csi, PerfectMapCSI) and env.csi.name == "ckm"
    assert not list(tmp_path.iterdir())  # no map was built
    env.reset(seed=20_000)
    truth = PerfectCSI(env.scenario)  # the changed world's channel, blockers included
    want = truth.candidate_gains(env.positions, 0, env.dynamics.probe_configs)
    np.testing.assert_array_equal(env.candidate_gains, want)
    assert env.csi.total_acquisitions == 0
    assert ckm_hash(cfg.ckm) == ckm_hash(load_config("quick").ckm)  # not in the map's hash
    with pytest.raises(ConfigError, match=r"ckm\.perfect"):
        load_config("quick", overrides=["ckm.perfect=true", "ckm.refresh.samples_per_slot=1"])
    # no map to measure again
    with pytest.raises(ConfigError, match=r"ckm\.perfect: .*remap"):
        load_config("quick", overrides=["ckm.perfect=true", "scenario.world_change.remap=true",
                                        "scenario.world_change.new_blockers=8"])  # fmt: skip


def test_a_map_without_error_is_not_trained_on(tmp_path):
    from policies.runs import new_run

    cfg = load_config("quick", overrides=["ckm.perfect=true"])
    with pytest.raises(ConfigError, match=r"ckm\.perfect: .*for evaluations"):
        new_run(cfg, "mappo-rbhr-ckm", "quick", 0, tmp_path, eval_episodes=2)
    assert not list(tmp_path.iterdir())  # no run folder


def test_worlds_pool_only_the_same_seeds():
    from sagin.experiments.map_age import _SERIES, _pool

    def part(seeds, see):
        mat = np.full((len(seeds), 2), see)
        series = {n: (tuple(seeds), mat) for n in _SERIES}
        return {**series, "refresh_acq": [80.0], "ao_acq": []}

    same = _pool([part([0, 1], 70.0), part([0, 1], 60.0)])
    seeds, mat = same["ckm_aged"]
    assert seeds == (0, 1) and mat.shape == (2, 4) and mat[0].tolist() == [70, 70, 60, 60]
    assert same["refresh_acq"] == [80.0, 80.0]
    # a world that flew seeds 0 and 2 does not pool with one that flew 0 and 1
    assert _pool([part([0, 1], 70.0), part([0, 2], 60.0)])["ckm_aged"] is None
    missing = part([0, 1], 60.0)
    missing["ao"] = None
    assert _pool([part([0, 1], 70.0), missing])["ao"] is None
    # a count pools with its series: no acquisitions beside a refreshed SEE that is not pooled
    lopsided = part([0, 1], 60.0)
    lopsided["ckm_refreshed"] = None
    assert _pool([part([0, 1], 70.0), lopsided])["refresh_acq"] == []


def test_the_recovered_share_is_paired_by_seed():
    from sagin.experiments.age_points import Change
    from sagin.experiments.map_age import _SERIES, _row

    def s(seeds, see):
        return tuple(seeds), np.array([[x, x] for x in see], dtype=float)

    series = {n: None for n in _SERIES} | {"refresh_acq": [], "ao_acq": []}
    # seed 2's refreshed evaluation is missing: the share is taken over seeds 0 and 1 only
    series |= {
        "ckm_aged": s([0, 1, 2], [60, 60, 90]),
        "ckm_remapped": s([0, 1, 2], [70, 70, 90]),
        "ckm_refreshed": s([0, 1], [68, 68]),
        "ckm_perfect": s([0, 1, 2], [65, 65, 95]),
    }
    row = _row("blocked8w0", (0.0, 8), 0, 0.1, Change("blocked", 8, 0), series)
    assert row["recovered"] == pytest.approx(0.8)  # (68 - 60) / (70 - 60)
    assert row["recovered_of_perfect"] == pytest.approx(1.6)  # (68 - 60) / (65 - 60)
    series["ckm_refreshed"] = s([3], [95])  # no seed in common: no share
    assert math.isnan(_row("b", (0.0, 8), 0, 0.1, Change("blocked", 8, 0), series)["recovered"])


def test_an_ao_arm_is_found_by_its_world_whatever_the_label_spells():
    from sagin.experiments.age_points import Change
    from sagin.experiments.map_age import _ao, _ao_acquisitions
    from sagin.experiments.records import RunRecord
    from sagin.experiments.registry import RunSpec

    def rec(label, seed, see):
        spec = RunSpec("sweep-map-age", label, "ao-joint-csi", "ao", seed, "quick", (), 2)
        counters = {"acquisitions_per_mission": 100.0 + seed}
        return RunRecord(spec, Path("."), {}, np.array([see, see]), None, counters)

    # "blocked8" (world 0 by default) and "blocked8w0" name the same world; w1 another
    records = [rec("ao-joint-csi:blocked8", 0, 5.0), rec("ao-joint-csi:blocked8w0", 1, 6.0),
               rec("ao-joint-csi:blocked8w1", 0, 7.0), rec("ao-joint-csi", 0, 8.0)]  # fmt: skip
    seeds, mat = _ao(records, Change("blocked", 8, 0))
    assert seeds == (0, 1) and mat[:, 0].tolist() == [5.0, 6.0]
    assert _ao_acquisitions(records, Change("blocked", 8, 0)) == [100.0, 101.0]
    assert _ao(records, None)[1][:, 0].tolist() == [8.0]
