"""Look-ahead features, the Greedy-CKM baseline, independent training seeds, warm start."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from sagin.baselines.greedy import GREEDY_OPTIONS, GreedyPolicy, greedy_scores, main
from sagin.config import ConfigError, load_config
from sagin.env.missions import (
    DEV_SEED,
    TEST_BLOCK,
    TEST_SEED,
    VALIDATION_SEED,
    random_policy,
    run_missions,
    training_seeds,
    validation_seeds,
)
from sagin.env.swarm import EnvOptions, SwarmEnv
from sagin.experiments.registry import COUNTER_SEED


@pytest.fixture(scope="module")
def cfg(tmp_path_factory):
    base = load_config("quick", overrides=["scenario.channel.num_realizations=4"])
    return dataclasses.replace(
        base,
        ckm=dataclasses.replace(
            base.ckm,
            spacing_m=50.0,
            map_spacing_m=10.0,
            cache_dir=str(tmp_path_factory.mktemp("ckm")),
        ),
    )


@pytest.fixture(scope="module")
def ckm_env(cfg) -> SwarmEnv:
    return SwarmEnv(cfg, GREEDY_OPTIONS)


def test_lookahead_gains_are_the_candidate_gains_where_each_heading_leads(ckm_env):
    env = ckm_env
    env.reset(seed=1)
    for _ in range(3):  # away from the start line, so the headings lead to different places
        env.step(random_policy(env.layout.nvec, 0)(None, env.action_masks()))
    g = env.lookahead_gains()
    u, k = env.num_agents, env.layout.num_headings
    assert g.shape == (u, k, env.scenario.num_bs, env.layout.num_shifts)
    pos = env.lookahead_positions()
    for h in (0, 3):
        np.testing.assert_array_equal(pos[:, h], env.proposed_positions(np.full(u, h)))
        at = np.clip(pos[:, h], env.area_lo, env.area_hi)  # masked headings: read at the edge
        direct = env.csi.candidate_gains(at, env.slot + 1, env.dynamics.probe_configs, agents=[])
        np.testing.assert_allclose(g[:, h], direct, rtol=1e-12)
    # Each heading moves v * delta_D where not forced to the goal direction.
    free = ~env._slot_masks.heading_fallback
    step = np.linalg.norm(pos - env.positions[:, None], axis=-1)
    np.testing.assert_allclose(step[free], env.step_m)


def test_lookahead_observation_holds_the_features_and_perfect_csi_counts_them(cfg):
    plain = SwarmEnv(cfg, EnvOptions(csi="perfect"))
    look = SwarmEnv(cfg, EnvOptions(csi="perfect", lookahead=True), scenario=plain.scenario)
    k, b, s = (int(n) for n in look.layout.nvec[:3])
    extra = k * b * s
    d0 = plain.observation_space["local"].shape[0]
    assert look.observation_space["local"].shape[0] == d0 + extra
    assert look.observation_space["global"] == plain.observation_space["global"]
    o0, _ = plain.reset(seed=4)
    o1, _ = look.reset(seed=4)
    assert all(look.observation_space.contains({k: v[i] for k, v in o1.items()}) for i in range(5))
    d_state = plain.observer.state_dim
    np.testing.assert_array_equal(o1["local"][:, :d_state], o0["local"][:, :d_state])
    np.testing.assert_array_equal(o1["local"][:, d_state + extra :], o0["local"][:, d_state:])
    feats = look.observer.gain_features(look.lookahead_gains(acquire=False)).reshape(
        look.num_agents, -1
    )
    np.testing.assert_allclose(o1["local"][:, d_state : d_state + extra], feats, rtol=1e-6)
    # Perfect CSI: K_dir probes per UAV and slot on top of the slot's own acquisition.
    assert look.csi.total_acquisitions - plain.csi.total_acquisitions == k * look.num_agents


def test_greedy_scores_split_the_power_over_last_load_plus_self():
    gains = np.ones((2, 1, 3, 1))
    snr = np.array([3.0, 3.0, 3.0])
    load = np.array([2, 0, 1])
    links = np.array([0, -1])
    s = greedy_scores(gains, snr, load, links)[:, 0, :, 0]
    # UAV 0 was on BS 0 (load 2 includes it); UAV 1 joins every BS.
    np.testing.assert_allclose(s[0], np.log2(1 + 3.0 / np.array([2, 1, 2])))
    np.testing.assert_allclose(s[1], np.log2(1 + 3.0 / np.array([3, 1, 2])))


def test_greedy_respects_masks_acquires_no_csi_and_beats_random(ckm_env):
    env = ckm_env
    policy = GreedyPolicy(env)
    obs, _ = env.reset(seed=5)
    while True:
        masks = env.action_masks()
        a = policy(obs, masks)
        offsets = env.layout.offsets
        assert masks[np.arange(len(a))[:, None], offsets[None] + a].all()
        obs, _, _, truncated, info = env.step(a)
        assert sum(info["violations"].values()) == 0
        if truncated:
            break
    assert info["episode"]["csi_acquisitions"] == 0
    greedy = run_missions(env, policy, [DEV_SEED, DEV_SEED + 1]).see_bpj.mean()
    rand = run_missions(env, random_policy(env.layout.nvec, 1), [DEV_SEED, DEV_SEED + 1])
    assert greedy > 1.3 * rand.see_bpj.mean()


def test_greedy_refuses_per_antenna_actions(cfg):
    env = SwarmEnv(cfg, EnvOptions(csi="perfect", ma_mode="antenna"))
    with pytest.raises(ConfigError, match="ma_mode"):
        GreedyPolicy(env)


def test_greedy_cli_writes_evaluation_and_rejects_bad_input(cfg, tmp_path, capsys):
    out = tmp_path / "g"
    args = ["--profile", "quick", "--episodes", "1", "--out", str(out)]
    args += ["--set", f"ckm.cache_dir={cfg.ckm.cache_dir}", "--set", "ckm.spacing_m=50"]
    args += ["--set", "ckm.map_spacing_m=10", "--set", "scenario.channel.num_realizations=4"]
    assert main(args) == 0
    assert (out / "evaluation" / "evaluation.csv").is_file()
    assert "0 CSI acquisitions" in capsys.readouterr().out
    assert main(["--profile", "quick", "--episodes", "0", "--out", str(tmp_path / "x")]) == 2
    assert "--episodes" in capsys.readouterr().err


def test_training_seeds_are_disjoint_blocks_apart_from_validation_and_test():
    a, b = training_seeds(0, 10_000), training_seeds(1, 10_000)
    assert not set(a) & set(b)
    val = set(validation_seeds(0, 10_000, 10))
    dev = set(range(DEV_SEED, DEV_SEED + 1000))
    sealed = set(range(TEST_SEED, TEST_SEED + TEST_BLOCK))
    counters = set(range(COUNTER_SEED, COUNTER_SEED + 1000))
    assert not dev & sealed and not val & sealed and not counters & sealed
    assert max(val) < DEV_SEED and not counters & dev
    for block in (a, b, training_seeds(9, 10_000)):
        assert not set(block) & val and not set(block) & dev and not set(block) & sealed
    assert validation_seeds(3, 200, 10) == list(range(VALIDATION_SEED, VALIDATION_SEED + 10))
    with pytest.raises(ConfigError, match="--eval-episodes"):
        validation_seeds(0, 200, DEV_SEED)
    with pytest.raises(ConfigError, match="--seed"):
        training_seeds(-1, 10)


def test_power_share_externality_is_the_others_gain_without_the_uav():
    from sagin.env.reward import power_share_externality

    snr = np.array([[100.0, 1.0], [100.0, 1.0], [50.0, 1.0], [1.0, 7.0], [3.0, 3.0]])
    links = np.array([0, 0, 0, 1, -1])
    ext = power_share_externality(snr, links, 2)
    d = np.log2(1 + snr[:3, 0] / 2) - np.log2(1 + snr[:3, 0] / 3)  # gain of each with one fewer
    np.testing.assert_allclose(ext, [d[1] + d[2], d[0] + d[2], d[0] + d[1], 0.0, 0.0])
    w = np.array([1.0, 2.0, 3.0, 1.0, 1.0])
    ext_w = power_share_externality(snr, links, 2, w)
    np.testing.assert_allclose(ext_w[0], 2 * d[1] + 3 * d[2])


def test_difference_credit_lowers_the_reward_of_shared_links_only(cfg):
    rng_actions = random_policy(np.array([8, 4, 9]), 0)
    envs = [
        SwarmEnv(cfg, EnvOptions(csi="perfect", reward_beta=1.0, credit=c))
        for c in ("hybrid", "difference")
    ]
    for env in envs:
        env.reset(seed=7)
    a = rng_actions(None, envs[0].action_masks())
    a[:, 1] = 0  # everybody requests the GBS: all shared
    a[0, 1] = 1  # but UAV 0 is alone on the ABS
    (_, r_h, *_), (_, r_d, *_, info) = (env.step(a) for env in envs)
    assert info["link_shares"]["ABS"] == 1 / envs[0].num_agents
    assert r_d[0] == pytest.approx(r_h[0])
    assert np.all(r_d[1:] < r_h[1:])


def test_random_layouts_differ_per_mission_repeat_per_seed_and_keep_constraints():
    from sagin.config.scenario import RANDOM_LAYOUT_GAP

    cfg_r = load_config(
        "quick", overrides=["scenario.mission.layout=random", "scenario.channel.num_realizations=2"]
    )
    env = SwarmEnv(cfg_r, EnvOptions(csi="perfect"))
    sc0 = env.scenario
    layouts = []
    for seed in (0, 1, 0):
        env.reset(seed=seed)
        layouts.append((env.scenario.starts_m.copy(), env.scenario.goals_m.copy()))
        # Same channel world, a new start/goal layout.
        assert env.scenario.scatterers_m is sc0.scatterers_m
    np.testing.assert_array_equal(layouts[0][0], layouts[2][0])
    assert not np.array_equal(layouts[0][0], layouts[1][0])
    gap = RANDOM_LAYOUT_GAP * cfg_r.scenario.uav.min_separation_m
    directions = set()
    for seed in range(12):
        env.reset(seed=seed)
        s, g = env.scenario.starts_m, env.scenario.goals_m
        d = np.linalg.norm(s[:, None] - s[None], axis=-1) + np.eye(len(s)) * 1e9
        assert d.min() >= gap - 1e-9
        directions.add(tuple(np.sign(np.round(g[0] - s[0], 6) * (np.abs(g[0] - s[0]) > 400))))
    assert len(directions) == 4
    res = run_missions(env, random_policy(env.layout.nvec, 3), [20000, 20001])
    assert all(e["arrival_error_m"] < 1e-6 for e in res.episodes)
    # The fixed layout's missions are unchanged by the option's existence.
    fixed = SwarmEnv(
        load_config("quick", overrides=["scenario.channel.num_realizations=2"]),
        EnvOptions(csi="perfect"),
    )
    fixed.reset(seed=0)
    np.testing.assert_array_equal(fixed.scenario.starts_m, fixed._base_scenario.starts_m)


def test_slot_bound_is_the_best_assignment_by_brute_force():
    import itertools

    from sagin.baselines.bound import slot_bound
    from sagin.ckm.csi import PerfectCSI
    from sagin.phy import channel
    from sagin.phy.link import slot_secrecy_rates

    cfg3 = load_config(
        "quick",
        overrides=[
            "scenario.uav.count=3",
            "scenario.channel.num_realizations=2",
            "scenario.gbs.capacity=2",
            "scenario.abs.capacity=1",
        ],
    )
    env = SwarmEnv(cfg3, EnvOptions(csi="perfect"))
    sc = env.scenario
    csi = PerfectCSI(sc)
    pos = sc.starts_m + np.array([180.0, 10.0])
    fading = channel.draw_fast_fading(np.random.default_rng(0), sc)
    res = slot_bound(sc, csi, pos, 5, fading, cfg3.scenario.leo.min_elevation_deg)
    shifted = sc.ma_nominal_m[None] + sc.ma_shifts_m[:, None, :]
    best = np.argmax(csi.candidate_gains(pos, 5, shifted, agents=[]), axis=2)
    vis = env.visible_links(pos, 5)
    top = -np.inf
    for links in itertools.product(range(-1, sc.num_bs), repeat=3):
        links = np.array(links)
        load = np.bincount(links[links >= 0], minlength=sc.num_bs)
        if np.any(load > sc.capacity) or not all(vis[i, b] for i, b in enumerate(links) if b >= 0):
            continue
        total = 0.0
        for b in range(sc.num_bs):  # each BS with its members' best-gain shifts
            if not np.any(links == b):
                continue
            ma = shifted[best[:, b]]
            r = slot_secrecy_rates(sc, pos, np.where(links == b, b, -1), ma, 5, fading, csi)
            total += r.ergodic_rate()[links == b].sum()
        top = max(top, total)
    assert res.rate_sum_bps_hz == pytest.approx(top, rel=1e-12)
    assert np.all(np.bincount(res.links[res.links >= 0], minlength=sc.num_bs) <= sc.capacity)
    assert res.rates_bps_hz.sum() == pytest.approx(res.rate_sum_bps_hz, rel=1e-12)


def test_model_selection_never_keeps_the_untrained_policy(tmp_path):
    from types import SimpleNamespace

    from policies.callbacks import SEEEvalCallback

    calls = []
    saved = []
    cb = SEEEvalCallback(lambda m: calls.append(m) or (1.0, 0.0), 1, tmp_path / "best.zip")
    model = SimpleNamespace(
        _n_updates=0,
        num_timesteps=0,
        save=lambda p: saved.append(p) or open(p, "w").close(),
        logger=SimpleNamespace(record=lambda *a, **k: None),
    )
    cb.model, cb.n_calls = model, 1
    assert cb._on_step() and calls == [] and not (tmp_path / "best.zip").exists()
    model._n_updates = 1
    cb.n_calls = 2
    assert cb._on_step() and len(calls) == 1 and (tmp_path / "best.zip").is_file()
    # The final model is kept only if it beats the best evaluation, atomically.
    assert not cb.consider(model, 0.5, "final") and cb.consider(model, 2.0, "final")
    assert not list(tmp_path.glob("*.tmp*"))


def test_random_layouts_that_cannot_fit_are_refused_at_configuration():
    with pytest.raises(ConfigError, match=r"scenario\.uav\.count"):
        load_config("paper", overrides=["scenario.mission.layout=random", "scenario.uav.count=80"])
    with pytest.raises(ConfigError, match=r"scenario\.mission\.layout"):
        load_config(
            "paper", overrides=["scenario.mission.layout=random", "scenario.mission.num_slots=30"]
        )
    assert load_config("paper", overrides=["scenario.uav.count=80"]).scenario.uav.count == 80


def test_relaxed_bound_is_the_brute_force_optimum_of_its_table_and_above_the_exhaustive():
    import itertools

    from sagin.baselines.bound import (
        achieved_rate_sum,
        local_search_slot,
        relaxed_slot_bound,
        single_user_rate_table,
        slot_bound,
    )
    from sagin.ckm.csi import PerfectCSI
    from sagin.phy import channel
    from sagin.phy.link import visible_links

    cfg4 = load_config(
        "quick",
        overrides=[
            "scenario.uav.count=4",
            "scenario.channel.num_realizations=3",
            "scenario.gbs.capacity=2",
            "scenario.abs.capacity=2",
            "scenario.leo.capacity=1",
        ],
    )
    env = SwarmEnv(cfg4, EnvOptions(csi="perfect"))
    sc = env.scenario
    csi = PerfectCSI(sc)
    min_elev = cfg4.scenario.leo.min_elevation_deg
    for slot, offset in ((3, [150.0, 20.0]), (20, [60.0, 200.0])):
        pos = sc.starts_m + np.array(offset)
        fading = channel.draw_fast_fading(np.random.default_rng(slot), sc)
        relaxed = relaxed_slot_bound(sc, csi, pos, slot, fading, min_elev)
        exact = slot_bound(sc, csi, pos, slot, fading, min_elev)
        # A relaxation: at least the exhaustive bound on the true link layer.
        assert relaxed.rate_sum_bps_hz >= exact.rate_sum_bps_hz * (1 - 1e-12)
        # Exact on its own table: brute force over every assignment.
        v = single_user_rate_table(sc, csi, pos, slot, fading)
        vis = visible_links(sc, pos, slot, min_elev)
        top = 0.0
        for links in itertools.product(range(-1, sc.num_bs), repeat=4):
            links = np.array(links)
            load = np.bincount(links[links >= 0], minlength=sc.num_bs)
            if np.any(load > sc.capacity) or not all(
                vis[i, b] for i, b in enumerate(links) if b >= 0
            ):
                continue
            top = max(top, sum(v[i, b, load[b] - 1] for i, b in enumerate(links) if b >= 0))
        assert relaxed.rate_sum_bps_hz == pytest.approx(top, rel=1e-12)
        assert relaxed.rates_bps_hz.sum() == pytest.approx(relaxed.rate_sum_bps_hz, rel=1e-12)
        load = np.bincount(relaxed.links[relaxed.links >= 0], minlength=sc.num_bs)
        assert np.all(load <= sc.capacity)
        # The local search: feasible, never below its start, at most the exhaustive optimum
        # (same shift rule), and it keeps every UAV served when asked to.
        start = np.where(relaxed.links >= 0, relaxed.links, 0)
        start_val = achieved_rate_sum(sc, csi, pos, start, slot, fading)
        for allow in (True, False):
            ls = local_search_slot(
                sc, csi, pos, slot, fading, min_elev, [start], allow_unserved=allow
            )
            assert (
                start_val * (1 - 1e-12) <= ls.rate_sum_bps_hz <= exact.rate_sum_bps_hz * (1 + 1e-12)
            )
            assert ls.rate_sum_bps_hz == pytest.approx(
                achieved_rate_sum(sc, csi, pos, ls.links, slot, fading), rel=1e-12
            )
            assert allow or np.all(ls.links >= 0)
    # The single-user table falls with the load (power split), never below zero.
    assert np.all(np.diff(v, axis=2) <= 1e-12) and np.all(v >= 0.0)


def test_eve_margins_match_the_svd_of_the_static_channel(cfg):
    from sagin.ckm.csi import PerfectCSI

    env = SwarmEnv(cfg, EnvOptions(csi="perfect", eve_feature=True))
    env.reset(seed=3)
    sc = env.scenario
    pos = np.array([[60.0, 80.0], [300.0, 290.0], [420.0, 100.0]])
    ma = np.broadcast_to(sc.ma_nominal_m, (3, *sc.ma_nominal_m.shape))
    got = env.eve_margins(pos, ma)
    csi = PerfectCSI(sc)
    paths = cfg.scenario.channel.num_paths
    h = csi.a2g_channels(0, pos, ma, np.ones((1, 3, paths)))[0]  # (3, M, K)
    g_e = csi.eve_channel(np.ones((1, paths)))[0]
    p = float(sc.tx_power_w[0])
    for i in range(3):
        _, sv, vh = np.linalg.svd(h[i])
        w = np.conj(vh[0])  # the dominant right singular vector: the matched beam
        want = np.log2(1 + p * sv[0] ** 2 / sc.uav_noise_w) - np.log2(
            1 + p * abs(g_e @ w) ** 2 / sc.eve_noise_w
        )
        assert got[i] == pytest.approx(want, rel=1e-9, abs=1e-9)
    obs, _ = env.reset(seed=3)
    plain = SwarmEnv(cfg, EnvOptions(csi="perfect"))
    assert obs["local"].shape[1] == plain.observation_space["local"].shape[0] + 1
    plain.reset(seed=3)
    assert env.csi.total_acquisitions == plain.csi.total_acquisitions  # no acquisition of its own


def test_random_eve_moves_per_mission_and_the_channel_follows(cfg):
    from sagin.phy import channel

    rnd = dataclasses.replace(
        cfg,
        scenario=dataclasses.replace(
            cfg.scenario, mission=dataclasses.replace(cfg.scenario.mission, eve="random")
        ),
    )
    env = SwarmEnv(rnd, EnvOptions(csi="perfect", eve_feature=True))
    seen = []
    for seed in (0, 1, 0):
        env.reset(seed=seed)
        e = env.scenario.eve_position_m
        assert env.area_lo[0] <= e[0] <= env.area_hi[0] and env.area_lo[1] <= e[1] <= env.area_hi[1]
        assert e[2] == cfg.scenario.eve.position_m[2]
        assert env.csi.scenario is env.scenario  # the GBS knows where this mission's Eve is
        seen.append(e.copy())
    np.testing.assert_array_equal(seen[0], seen[2])
    assert not np.allclose(seen[0], seen[1])
    f = np.ones((1, cfg.scenario.channel.num_paths))
    env.reset(seed=0)
    g0 = channel.eve_channel(env.scenario, f)
    env.reset(seed=1)
    assert not np.allclose(g0, channel.eve_channel(env.scenario, f))
    # Starts and goals are the fixed layout's: only Eve moved.
    np.testing.assert_array_equal(env.scenario.starts_m, env._base_scenario.starts_m)


def test_reward_position_current_scores_the_decision_where_the_uav_is(cfg):
    from sagin.env.missions import random_policy

    opts = dict(csi="perfect", reward_beta=1.0)
    nxt = SwarmEnv(cfg, EnvOptions(**opts))
    cur = SwarmEnv(cfg, EnvOptions(reward_position="current", **opts))
    pol = random_policy(nxt.layout.nvec, seed=4)
    for env in (nxt, cur):
        env.reset(seed=7)
    for _ in range(3):
        masks = nxt.action_masks()
        np.testing.assert_array_equal(masks, cur.action_masks())
        a = pol(nxt._obs(), masks)
        pos_before = cur.positions.copy()
        _, r_next, *_, info_n = nxt.step(a)
        _, r_cur, *_, info_c = cur.step(a)
        # Same dynamics and the same measured metrics; the reward differs only by position.
        np.testing.assert_array_equal(nxt.positions, cur.positions)
        np.testing.assert_allclose(info_n["secrecy_rate_bps_hz"], info_c["secrecy_rate_bps_hz"])
        assert not np.allclose(r_next, r_cur)
        assert np.all(np.linalg.norm(cur.positions - pos_before, axis=1) > 0)


def test_bound_summary_table_reads_every_method_of_a_policy(tmp_path, capsys):
    import json

    from sagin.baselines.bound.__main__ import main as bound_main

    shares = {"none": 0.0, "GBS": 0.5, "ABS": 0.3, "LEO1": 0.1, "LEO2": 0.1}
    base = {
        "seeds": [1, 2],
        "policy_see_bpj": [90.0, 110.0],
        "policy_link_shares": shares,
        "link_shares": shares,
        "feasible_link_shares": shares,
    }
    ex = dict(
        base, method="exhaustive", bound_see_bpj=[120.0, 120.0], achieved_see_bpj=[120.0, 120.0]
    )
    rel = dict(
        base, method="relaxed", bound_see_bpj=[150.0, 150.0], achieved_see_bpj=[118.0, 118.0]
    )
    run = tmp_path / "quick" / "arm__s0"
    (run / "relaxed").mkdir(parents=True)
    (run / "bound.json").write_text(json.dumps(ex))
    (run / "relaxed" / "bound.json").write_text(json.dumps(rel))
    assert bound_main(["--summary", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    row = [line for line in out.splitlines() if line.startswith("| quick/arm__s0")]
    assert row == [
        "| quick/arm__s0 | 100 | 120 | 150 | 118 | — | 0.833 | 0.00 / 0.50 / 0.30 / 0.20 → "
        "0.00 / 0.50 / 0.30 / 0.20 |"
    ]
    assert (tmp_path / "summary.md").read_text() == out
    assert bound_main(["--summary", str(tmp_path / "missing")]) == 2
