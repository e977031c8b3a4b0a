"""Diagnostic: the error of the GBS candidate gains (what the observation is made of) that the
shipped paper model reads along its own paths, in the shadows of 8 new blockers and outside,
with the aged map, a refresh or the map measured again; and the share of the UAV-slots in a
shadow served by the GBS. 4 development missions (20000-20003), N_ff = 16.

    python results/diagnostics/beyond-paper/candidate_gain_errors.py [KEY=VALUE ...]

with the overrides of candidate_gain_errors.txt (one line each). Reads the environment's
true channel (a private attribute): a diagnostic, not an API.
"""

import sys

import numpy as np

from sagin.config import Config, apply_overrides, from_dict, to_dict
from sagin.env.missions import model_policy, resolve_run
from sagin.env.swarm import SwarmEnv
from sagin.evaluate import _load_model
from sagin.phy.blockage import direct_path_blocked
from sagin.variants import get_variant

sets = ["scenario.world_change.new_blockers=8", "scenario.channel.num_realizations=16"]
sets += sys.argv[1:]
run = resolve_run("results/paper/mappo-rbhr-ckm__s0")
run = run._replace(config=from_dict(Config, apply_overrides(to_dict(run.config), sets)))
env = SwarmEnv(run.config, get_variant(run.variant).env_options(run.config, true_metrics=True))
policy = model_policy(_load_model(run))
truth, sc = env._truth, env.scenario
gbs = sc.config.a2g_stations()[0][1].position_m
for m, seed in enumerate(range(20000, 20004)):
    obs, _ = env.reset(seed=seed)
    errs: dict[str, list[np.ndarray]] = {"blocked": [], "clear": []}
    served = {"blocked": 0, "clear": 0}
    count = {"blocked": 0, "clear": 0}
    while True:
        g = env.candidate_gains  # (U, B, S), from the environment's CSI source
        gt = truth.candidate_gains(env.positions, env.slot, env.dynamics.probe_configs, agents=[])
        rx = np.c_[env.positions, np.full(len(env.positions), sc.config.uav.altitude_m)]
        shadow = direct_path_blocked(rx, gbs, sc.blockers_m)
        e = 10 * np.log10(g[:, 0, :] / gt[:, 0, :])  # the GBS, every rigid-body shift
        obs, _, _, truncated, info = env.step(policy(obs, env.action_masks()))
        links = env.history()["links"][-1]
        for name, sel in (("blocked", shadow), ("clear", ~shadow)):
            errs[name].append(e[sel].ravel())
            count[name] += int(sel.sum())
            served[name] += int((links[sel] == 0).sum())
        if truncated:
            break
    out = [f"m{m} SEE {info['episode']['see_swarm_bpj']:.0f}"]
    for name, parts in errs.items():
        x = np.concatenate(parts)
        share = served[name] / max(count[name], 1)
        out.append(
            f"{name}: n={count[name]} GBS-served {share:.2f} err mean {x.mean():+.2f} dB "
            f"|err| {np.abs(x).mean():.2f}"
        )
    print(" | ".join(out), flush=True)
