"""Counters of one run for Tables online_complexity and csi_overhead2 (Sec. V-E).

* Multiplications per slot are counted from the networks that act: forward hooks on every
  ``nn.Linear`` of the loaded model record ``rows x in x out`` while ``predict`` answers one
  slot's ``U`` observations, so only what inference actually runs is counted (MAPPO's critic,
  unused at execution, is not). Biases, activations and the masked softmax are not
  multiplications of weight matrices and are left out (O(U x outputs), below 1 %).
* Inference time per slot is the median wall time of ``predict`` on one slot's ``U``
  observations (without the hooks) over max(N, 20) calls.
* CSI acquisitions per mission come from the CSI source's counters after one mission of the
  variant's *training* environment (the one ``train.py`` builds): one acquisition is one agent
  obtaining instantaneous CSI (``sagin.ckm.csi``); CKM sources count none.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import yaml

from sagin.config import Config, from_dict, load_config, to_dict
from sagin.experiments.registry import COUNTER_SEED

if TYPE_CHECKING:
    from torch import nn

    from sagin.experiments.registry import RunSpec

__all__ = ["count_multiplications", "measure_learned", "probe_counters", "torch_modules"]


def count_multiplications(modules: Iterable[nn.Module], call: Callable[[], Any]) -> int:
    """Weight multiplications of every ``nn.Linear`` among ``modules`` during ``call()``.

    A Linear applied to ``rows`` input vectors costs ``rows * in_features * out_features``.
    """
    from torch import nn

    total = 0

    def hook(module: nn.Module, inputs: tuple[Any, ...], output: Any) -> None:
        nonlocal total
        assert isinstance(module, nn.Linear)
        rows = inputs[0].numel() // module.in_features
        total += rows * module.in_features * module.out_features

    linears = {id(m): m for mod in modules for m in mod.modules() if isinstance(m, nn.Linear)}
    handles = [m.register_forward_hook(hook) for m in linears.values()]
    try:
        call()
    finally:
        for h in handles:
            h.remove()
    return total


def torch_modules(model: Any) -> list[nn.Module]:
    """The torch modules of an SB3-style model: ``model.policy``, else its module attributes."""
    from torch import nn

    policy = getattr(model, "policy", None)
    if isinstance(policy, nn.Module):
        return [policy]
    return [v for v in vars(model).values() if isinstance(v, nn.Module)]


def _config(run_dir: Path) -> Config:
    return from_dict(Config, yaml.safe_load((run_dir / "config.yaml").read_text()))


def _training_env(variant_name: str, cfg: Config) -> Any:
    """The variant's training environment, as training builds it (for its counters)."""
    from sagin.env.swarm import SwarmEnv
    from sagin.variants import get_variant

    variant = get_variant(variant_name)
    options = variant.env_options(cfg, true_metrics=variant.options.csi != "ckm")
    return variant, SwarmEnv(cfg, options)


def measure_learned(run_dir: Path, mission_seed: int = COUNTER_SEED) -> dict[str, Any]:
    """Counters of a trained run: one mission of its final model in its training env.

    :returns: the ``counters.json`` of the run: ``acquisitions_per_mission``,
        ``multiplications_per_slot`` (all U agents), ``inference_s_per_slot``, and
        ``training_missions`` (``train.episodes`` of the run).
    """
    import json

    from policies.factory import load_variant_model

    cfg = _config(run_dir)
    name = json.loads((run_dir / "run.json").read_text())["algo"]
    _, env = _training_env(name, cfg)
    # Any: MAPPO's (MaskablePPO's) and MADDPG's predict take action_masks, BaseAlgorithm's not.
    model: Any = load_variant_model(name, run_dir / "final_model.zip", cfg)
    modules = torch_modules(model)
    obs, _ = env.reset(seed=mission_seed)
    first_obs, first_masks = obs, env.action_masks()
    mults: list[int] = []
    while True:
        masks = env.action_masks()
        box: dict[str, Any] = {}

        def act(o: Any = obs, m: Any = masks, out: dict[str, Any] = box) -> None:
            out["a"], _ = model.predict(o, action_masks=m, deterministic=True)

        mults.append(count_multiplications(modules, act))
        obs, _, _, truncated, info = env.step(np.asarray(box["a"], dtype=np.int64))
        if truncated:
            break
    # Timing without the hooks: predict on the first slot's U observations, repeated; the
    # median resists the odd descheduled call on a shared machine.
    times = []
    for _ in range(max(env.num_slots, 20)):
        t = time.perf_counter()
        model.predict(first_obs, action_masks=first_masks, deterministic=True)
        times.append(time.perf_counter() - t)
    inference_s = float(np.median(times))
    return {
        "acquisitions_per_mission": float(info["csi_acquisitions"]),
        "multiplications_per_slot": float(np.mean(mults)),
        "inference_s_per_slot": inference_s,
        "training_missions": cfg.train.episodes,
        "num_uavs": env.num_agents,
        "num_slots": env.num_slots,
        "counts_acquisitions": bool(env.csi.counts_acquisitions),
    }


def probe_counters(spec: RunSpec) -> tuple[str, dict[str, Any]]:
    """One random masked mission of the variant's training env: its CSI counters.

    :returns: the resolved ``config.yaml`` text and ``counters.json``.
    """
    from sagin.env.actions import random_masked_actions

    cfg = load_config(spec.profile, overrides=list(spec.overrides))
    _, env = _training_env(spec.variant, cfg)
    rng = np.random.default_rng(spec.seed)
    env.reset(seed=COUNTER_SEED + spec.seed)
    while True:
        a = random_masked_actions(env.action_masks(), env.layout.nvec, rng)
        _, _, _, truncated, info = env.step(a)
        if truncated:
            break
    counters = {
        "acquisitions_per_mission": float(info["csi_acquisitions"]),
        "training_missions": cfg.train.episodes,
        "num_uavs": env.num_agents,
        "num_slots": env.num_slots,
        "counts_acquisitions": bool(env.csi.counts_acquisitions),
    }
    return yaml.safe_dump(to_dict(cfg), sort_keys=False), counters
