"""Greedy-CKM: a one-step look-ahead heuristic that reads only the channel knowledge map.

    python -m sagin.baselines.greedy --profile quick --episodes 10 --out logs/greedy-ckm

A reference point for the learned methods ("what a heuristic gets"): every slot each
UAV, on its own, scores every allowed (heading, link, rigid-body shift) by the single-user
rate it would get at the position the heading leads to, with the BS's power split over the
users it served in the last slot plus itself,

    score(k, b, s) = log2(1 + (P_b / sigma^2) G_b,s(q_k) / n_b),
    n_b = c_b[n-1] + [b is not the UAV's last link],

where ``G_b,s(q_k)`` is the candidate gain of link ``b`` with shift ``s`` at the look-ahead
position ``q_k`` (:meth:`SwarmEnv.lookahead_gains`: the map's static beamforming gain for the
A2G BSs, the LoS gain from the ephemerides for the satellites) and ``c_b[n-1]`` the load the
observation shows. It takes the argmax. It uses no CSI acquisition (the map and the
ephemerides only), no eavesdropper knowledge and no interference model: the RZF precoder
suppresses the interference, the power split is the equal split of the link layer
(:func:`sagin.phy.link.serve_users`). Collisions and capacity overflow go to the environment's
resolver like every other method's requests.

The rule depends only on what a UAV observes (its look-ahead gains and the loads), so the
shared actor with ``EnvOptions(lookahead=True)`` can represent it exactly; the warm-started arm
``mappo-rbhr-ckm-bc`` (:mod:`policies.imitation`) starts from its behaviour clone.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from numpy.typing import NDArray

from sagin import cli
from sagin.config import Config, ConfigError, to_dict
from sagin.env.swarm import EnvOptions, SwarmEnv

__all__ = ["GREEDY_OPTIONS", "GreedyPolicy", "greedy_scores", "main", "run_greedy"]

GREEDY_OPTIONS = EnvOptions(csi="ckm", true_metrics=True)
"""The environment of Greedy-CKM: observations from the map, metrics on the true channel."""


def greedy_scores(
    lookahead_gains: NDArray[np.float64],
    snr_scale: NDArray[np.float64],
    load: NDArray[np.int64],
    links: NDArray[np.int64],
) -> NDArray[np.float64]:
    """Single-user rate estimate of every candidate (heading, link, shift) [bit/s/Hz].

    :param lookahead_gains: (U, K_dir, B, S) candidate gains at the look-ahead positions.
    :param snr_scale: (B,) ``P_b / sigma^2``.
    :param load: (B,) UAVs each BS served in the last slot.
    :param links: (U,) each UAV's last link (-1: none).
    :return: (U, K_dir, B, S) ``log2(1 + P_b G / (sigma^2 n_b))`` with ``n_b`` the last load
        plus the UAV itself where it is not among it.
    """
    b = lookahead_gains.shape[2]
    joining = links[:, None] != np.arange(b)[None, :]  # (U, B)
    n = load[None, :] + joining  # (U, B) users sharing the BS's power if the UAV joins
    snr = lookahead_gains * (snr_scale / n)[:, None, :, None]
    return np.log2(1.0 + snr)


class GreedyPolicy:
    """The Greedy-CKM decision rule as a policy ``(obs, masks) -> actions`` of ``env``.

    :param env: a rigid-body-shift environment (``ma_mode="shift"``); its CSI source gives
        the look-ahead gains, so Greedy-CKM runs it with ``csi="ckm"``.
    """

    def __init__(self, env: SwarmEnv) -> None:
        if env.options.ma_mode != "shift":
            raise ConfigError("Greedy-CKM chooses rigid-body shifts: needs ma_mode='shift'")
        self.env = env

    def __call__(
        self, obs: dict[str, NDArray[np.float32]], masks: NDArray[np.bool_]
    ) -> NDArray[np.int64]:
        del obs
        env = self.env
        k, b, s = (int(n) for n in env.layout.nvec[:3])
        # Under the CKM the look-ahead is free; under perfect CSI it is K_dir probes per UAV.
        scores = greedy_scores(env.lookahead_gains(), env.snr_scale, env.load, env.links)
        h_mask, l_mask, m_mask = masks[:, :k], masks[:, k : k + b], masks[:, k + b : k + b + s]
        allowed = h_mask[:, :, None, None] & l_mask[:, None, :, None] & m_mask[:, None, None, :]
        scores = np.where(allowed, scores, -np.inf)
        best = np.argmax(scores.reshape(len(scores), -1), axis=1)
        return np.stack(np.unravel_index(best, (k, b, s)), axis=1).astype(np.int64)


def run_greedy(
    cfg: Config,
    out: Path,
    *,
    episodes: int = 5,
    eval_seed: int | None = None,
    profile: str = "",
    overrides: Sequence[str] = (),
    env: SwarmEnv | None = None,
) -> Any:
    """Fly missions ``eval_seed ..`` with Greedy-CKM and write its run folder ``out``
    (``config.yaml``, ``run.json``, ``evaluation/``).

    :param eval_seed: the first mission seed (default :data:`sagin.env.missions.DEV_SEED`).
    :param profile: the profile ``cfg`` came from, with ``overrides`` (for ``run.json``).
    :param env: Greedy-CKM's environment of ``cfg``, if already built.
    :returns: the evaluation (:class:`sagin.env.missions.EvalResult`).
    :raises ConfigError: a configuration Greedy-CKM cannot fly.
    """
    from sagin.env.missions import DEV_SEED, run_missions, write_results

    env = SwarmEnv(cfg, GREEDY_OPTIONS) if env is None else env
    policy = GreedyPolicy(env)
    out.mkdir(parents=True, exist_ok=True)
    (out / "config.yaml").write_text(yaml.safe_dump(to_dict(cfg), sort_keys=False))
    meta = {"algo": "greedy-ckm", "profile": profile, "overrides": list(overrides)}
    (out / "run.json").write_text(json.dumps(meta, indent=2))
    first = DEV_SEED if eval_seed is None else eval_seed
    seeds = list(range(first, first + episodes))
    t0 = time.perf_counter()
    res = run_missions(env, policy, seeds)
    write_results(out / "evaluation", [("greedy-ckm", res)])
    m, h = res.mean_ci
    acq = float(np.mean([e["csi_acquisitions"] for e in res.episodes]))
    print(
        f"greedy-ckm: SEE {m:.1f} ± {h:.1f} bit/J over {len(seeds)} missions (95 % CI); "
        f"{acq:.0f} CSI acquisitions per mission [{time.perf_counter() - t0:.0f} s]"
    )
    print(f"results in {out}/")
    return res


def main(argv: list[str] | None = None) -> int:
    """Fly evaluation missions with Greedy-CKM and write the evaluation outputs."""
    if (refused := cli.load_plugins()) is not None:  # e.g. a plugin's channel model
        return refused
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    from sagin.env.missions import DEV_SEED

    ap = argparse.ArgumentParser(
        prog="python -m sagin.baselines.greedy",
        description=__doc__.splitlines()[0],
        formatter_class=cli.HelpFormatter,
    )
    cli.add_config_arguments(ap)
    ap.add_argument("--episodes", type=int, default=5, help="missions (one per seed)")
    ap.add_argument("--eval-seed", type=int, default=DEV_SEED, help="first mission seed")
    ap.add_argument("--out", default=None, help="run folder (default logs/greedy-ckm__...)")
    args = ap.parse_args(argv)
    try:
        cfg: Config = cli.config_from_args(args)
        if args.episodes < 1:
            raise ConfigError(f"--episodes: must be >= 1, got {args.episodes}")
        env = SwarmEnv(cfg, GREEDY_OPTIONS)
        GreedyPolicy(env)  # refuses a configuration it cannot fly, before any folder
    except ConfigError as exc:
        return cli.refuse(exc)
    profile = cli.profile_of(args)
    out = cli.run_folder(args.out, "logs", "greedy-ckm", profile)
    run_greedy(cfg, out, episodes=args.episodes, eval_seed=args.eval_seed, profile=profile,
               overrides=cli.overrides_of(args), env=env)  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
