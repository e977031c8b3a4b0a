"""AO baselines: constraints, monotone per-slot objective, restrictions, counters, CLI."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from sagin.baselines.ao import (
    AO_VARIANTS,
    AOPolicy,
    evaluate_ao,
    get_ao_variant,
    link_layer_multiplications,
)
from sagin.baselines.ao.__main__ import main
from sagin.config import ConfigError, load_config
from sagin.env.missions import random_policy, run_missions
from sagin.env.swarm import EnvOptions, SwarmEnv
from sagin.phy.scenario import GBS

SMALL = [
    "scenario.channel.num_realizations=4",
    "ao.restarts=2",
    "ao.iterations=2",
]


@pytest.fixture(scope="module")
def cfg():
    return load_config("quick", overrides=SMALL)


@pytest.fixture(scope="module")
def missions(cfg):
    """One mission per variant, with every slot's info and the policy's counters."""
    out = {}
    for name, variant in AO_VARIANTS.items():
        env = SwarmEnv(cfg, variant.options)
        policy = AOPolicy(env, variant, cfg.ao)
        obs, _ = env.reset(seed=3)
        policy.reset(3)
        infos = []
        while True:
            obs, _, _, truncated, info = env.step(policy(obs, env.action_masks()))
            infos.append(info)
            if truncated:
                break
        out[name] = (env, policy, infos)
    return out


def test_each_variant_differs_from_joint_only_in_its_restriction():
    joint = AO_VARIANTS["ao-joint-csi"]
    assert joint.heading and joint.link and joint.ma
    expected = {
        "ao-fpa-csi": ("ma", "ma", "fixed"),
        "ao-gn-csi": ("link", "link", "gbs"),
        "ao-straight-csi": ("heading", "trajectory", "straight"),
    }
    for name, (block, option, value) in expected.items():
        v = AO_VARIANTS[name]
        blocks = {f: getattr(v, f) != getattr(joint, f) for f in ("heading", "link", "ma")}
        assert [f for f, differs in blocks.items() if differs] == [block]
        diff = [
            f.name
            for f in dataclasses.fields(EnvOptions)
            if getattr(v.options, f.name) != getattr(joint.options, f.name)
        ]
        assert diff == [option]
        assert getattr(v.options, option) == value
        assert v.options.csi == "perfect"


def test_unknown_variant_is_a_clear_error():
    with pytest.raises(ConfigError, match="ao-joint-csi"):
        get_ao_variant("ao-magic")


def test_policy_refuses_an_environment_of_another_variant(cfg):
    env = SwarmEnv(cfg, AO_VARIANTS["ao-joint-csi"].options)
    with pytest.raises(ValueError, match="trajectory"):
        AOPolicy(env, AO_VARIANTS["ao-straight-csi"], cfg.ao)


@pytest.mark.parametrize("name", list(AO_VARIANTS))
def test_no_constraint_is_ever_violated(missions, name):
    env, _, infos = missions[name]
    assert len(infos) == env.num_slots
    for info in infos:
        assert all(v == 0 for v in info["violations"].values()), info["violations"]
        assert np.all(np.isfinite(info["secrecy_rate_bps_hz"]))
    assert infos[-1]["episode"]["arrival_error_m"] < 1e-6
    # Capacity, checked from the assignments themselves.
    links = env.history()["links"]
    for b, cap in enumerate(env.scenario.capacity):
        assert np.all((links == b).sum(axis=1) <= cap)


@pytest.mark.parametrize("name", list(AO_VARIANTS))
def test_never_ends_below_its_initialization(missions, name):
    _, policy, _ = missions[name]
    init = np.array(policy.counters.objective_init)
    final = np.array(policy.counters.objective_final)
    assert len(init) == len(final) > 0
    assert np.all(final >= init)
    if name == "ao-joint-csi":
        assert np.any(final > init * 1.001)  # the blocks do find better decisions


def test_restrictions_hold_in_the_flown_missions(missions):
    env, _, _ = missions["ao-gn-csi"]
    assert set(np.unique(env.history()["links"])) <= {GBS, -1}
    env, _, _ = missions["ao-fpa-csi"]
    ma = env.history()["ma_positions_m"]
    assert np.allclose(ma, env.scenario.ma_nominal_m)
    env, _, _ = missions["ao-straight-csi"]
    pos = env.history()["positions_m"]
    sc = env.scenario
    # Straight line at constant speed: every position lies on the start-goal segment.
    d = sc.goals_m - sc.starts_m
    t = np.einsum("nui,ui->nu", pos - sc.starts_m, d) / np.einsum("ui,ui->u", d, d)
    off = pos - (sc.starts_m + t[..., None] * d)
    assert np.max(np.linalg.norm(off, axis=-1)) < 1e-6
    env, _, _ = missions["ao-joint-csi"]
    assert len(np.unique(env.history()["links"])) > 1  # link selection is used
    assert not np.allclose(env.history()["ma_positions_m"][1:], env.scenario.ma_nominal_m)


def test_acquisition_counts_follow_the_papers_accounting(missions, cfg):
    u, n, r = cfg.scenario.uav.count, cfg.scenario.mission.num_slots, cfg.ao.restarts
    _, policy, _ = missions["ao-straight-csi"]
    assert policy.counters.summary()["acquisitions_per_mission"] == u * n  # O(U T)
    _, policy, _ = missions["ao-joint-csi"]
    acq = np.array(policy.counters.acquisitions)
    k_dir = cfg.scenario.mission.num_headings
    # Each restart probes every allowed heading of every UAV: between 1 and K_dir per UAV.
    assert np.all(acq[:-1] >= r * u) and np.all(acq[:-1] <= r * u * k_dir)
    assert acq[-1] == u  # the landing: one given position per UAV
    assert acq[:-1].mean() > 2 * r * u  # several headings are allowed mid-mission


def test_multiplication_counts():
    served = np.array([2, 0, 1])
    dims = np.array([[4, 16], [4, 16], [64, 64]])
    reals = np.array([10, 10, 1])
    expect = 10 * (2 * 16 * 16 + 4 * 16 + 8) + 1 * (64**2 * 64 + 64 + 1)
    assert link_layer_multiplications(served, dims, reals) == expect


def test_multiplications_order_of_the_variants(missions):
    per = {n: p.counters.summary()["multiplications_per_slot"] for n, (_, p, _) in missions.items()}
    assert all(v > 0 for v in per.values())
    # Each restriction removes a block: no restricted variant costs more than AO-Joint.
    assert all(per[n] < per["ao-joint-csi"] for n in per if n != "ao-joint-csi")


def test_tight_capacity_is_respected_by_the_assignment():
    cfg = load_config(
        "quick",
        overrides=[
            *SMALL,
            "ao.restarts=1",
            "scenario.gbs.capacity=2",
            "scenario.abs.capacity=2",
            "scenario.leo.capacity=1",
        ],
    )
    variant = AO_VARIANTS["ao-joint-csi"]
    env = SwarmEnv(cfg, variant.options)
    policy = AOPolicy(env, variant, cfg.ao)
    obs, _ = env.reset(seed=0)
    policy.reset(0)
    for _ in range(6):
        a = policy(obs, env.action_masks())
        counts = np.bincount(a[:, 1], minlength=env.scenario.num_bs)
        assert np.all(counts <= env.scenario.capacity)  # the requests already fit
        obs, _, _, _, info = env.step(a)
        assert info["violations"]["capacity"] == 0
        assert info["overrides"]["link"] == 0


def test_ao_joint_beats_the_random_masked_policy(cfg):
    variant = AO_VARIANTS["ao-joint-csi"]
    res, counters = evaluate_ao(cfg, variant, episodes=1, first_seed=10_000)
    env = SwarmEnv(cfg, variant.options)
    rnd = run_missions(env, random_policy(env.layout.nvec), [10_000])
    assert res.see_bpj[0] > 1.2 * rnd.see_bpj[0]
    assert counters["inference_s_per_slot"] > 0


def test_command_line_writes_the_evaluation_outputs(tmp_path, capsys):
    out = tmp_path / "run"
    rc = main(
        [
            "ao-straight-csi",
            "--profile",
            "quick",
            "--episodes",
            "1",
            "--seed",
            "4",
            "--out",
            str(out),
            "--no-plots",
            *[x for kv in SMALL for x in ("--set", kv)],
        ]
    )
    assert rc == 0
    assert "SEE" in capsys.readouterr().out
    rows = (out / "evaluation" / "evaluation.csv").read_text().splitlines()
    assert rows[0].startswith("policy,seed,see_bpj") and len(rows) == 2
    assert rows[1].startswith("ao-straight-csi,20000,")
    counters = json.loads((out / "counters.json").read_text())
    assert counters["acquisitions_per_mission"] == 5 * 40
    assert counters["restarts"] == 2 and counters["iterations"] == 2
    assert json.loads((out / "run.json").read_text())["algo"] == "ao-straight-csi"
    assert "ao:" in (out / "config.yaml").read_text()
    assert (out / "evaluation" / "evaluation.md").is_file()


def test_command_line_rejects_bad_input(tmp_path, capsys):
    assert main(["ao-joint-csi", "--set", "ao.restarts=0", "--out", str(tmp_path)]) == 2
    assert "ao.restarts" in capsys.readouterr().err
    assert main(["ao-joint-csi", "--episodes", "0", "--out", str(tmp_path)]) == 2
    with pytest.raises(SystemExit):
        main(["ao-nothing"])


def test_ao_seed_is_given_once(tmp_path, capsys):
    rc = main(["ao-joint-csi", "--seed", "3", "--set", "ao.seed=5", "--out", str(tmp_path)])
    assert rc == 2
    assert "ao.seed" in capsys.readouterr().err


def test_mission_objective_is_the_missions_see_with_the_slot_added(cfg):
    """``ao.objective: mission`` scores a candidate by (bits so far + its bits) / (energy so far
    + its energy), problem P1's ratio; at slot 0 that is the slot's own SEE."""
    variant = AO_VARIANTS["ao-joint-csi"]
    mission_cfg = dataclasses.replace(cfg.ao, objective="mission")
    env = SwarmEnv(cfg, variant.options)
    slot_ao, mission_ao = AOPolicy(env, variant, cfg.ao), AOPolicy(env, variant, mission_cfg)
    obs, _ = env.reset(seed=5)
    from sagin.phy import channel

    fading = channel.draw_fast_fading(np.random.default_rng(0), env.scenario)
    plan = env.preview(random_policy(env.layout.nvec, 0)(obs, env.action_masks()))
    assert mission_ao._objective(plan, fading) == pytest.approx(slot_ao._objective(plan, fading))
    for _ in range(3):
        obs, *_ = env.step(slot_ao(obs, env.action_masks()))
    bits, joules = env.mission_totals()
    assert bits > 0 and joules > 0
    plan = env.preview(random_policy(env.layout.nvec, 1)(obs, env.action_masks()))
    slot_see = slot_ao._objective(plan, fading)
    sc = env.scenario
    from sagin.phy.energy import propulsion_power_w

    dt = sc.config.mission.slot_s
    slot_joules = propulsion_power_w(plan.flown_m / dt, sc.config.uav.propulsion).sum() * dt
    expected = (bits + slot_see * slot_joules) / (joules + slot_joules)
    assert mission_ao._objective(plan, fading) == pytest.approx(expected, rel=1e-9)
    with pytest.raises(ConfigError, match=r"ao\.objective"):
        load_config("quick", overrides=["ao.objective=episode"])
