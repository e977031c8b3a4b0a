"""One AO baseline's run folder: :func:`run_ao` flies its evaluation missions and writes
``config.yaml``, ``run.json``, ``evaluation/`` and ``counters.json`` (what
``python -m sagin.baselines.ao`` and the experiment runner both call)."""

from __future__ import annotations

import json
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import yaml

from sagin.baselines.ao.policy import AO_VARIANTS, evaluate_ao
from sagin.config import Config, ConfigError, load_config, to_dict
from sagin.env.missions import DEV_SEED, write_results

__all__ = ["ao_config", "run_ao"]


def ao_config(
    profile: str,
    config_file: str | None = None,
    overrides: Sequence[str] = (),
    seed: int | None = None,
) -> Config:
    """The configuration of an AO run: profile, file, overrides, then ``ao.seed = seed``.

    :raises ConfigError: ``ao.seed`` given both as ``seed`` and in ``overrides``.
    """
    seed_set = [f"ao.seed={seed}"] if seed is not None else []
    if seed_set and any(o.split("=", 1)[0].strip() == "ao.seed" for o in overrides):
        raise ConfigError("ao.seed: given both by --seed and by --set; pass one")
    return load_config(profile, config_file, [*overrides, *seed_set])


def run_ao(
    cfg: Config,
    variant: str,
    out: Path,
    *,
    episodes: int = 5,
    eval_seed: int = DEV_SEED,
    profile: str = "",
    overrides: Sequence[str] = (),
    config_file: str | None = None,
) -> tuple[Any, dict[str, Any]]:
    """Fly missions ``eval_seed ..`` with the AO ``variant`` and write its run folder ``out``.

    :param profile: the profile ``cfg`` came from, with ``overrides`` and ``config_file``
        (for ``run.json``). Figures are the command line's (``python -m sagin.baselines.ao``).
    :returns: the evaluation (:class:`sagin.env.missions.EvalResult`) and ``counters.json``.
    """
    out.mkdir(parents=True, exist_ok=True)
    stamp = time.strftime("%Y%m%d-%H%M%S")
    (out / "config.yaml").write_text(yaml.safe_dump(to_dict(cfg), sort_keys=False))
    meta = {
        "algo": variant,
        "profile": profile,
        "seed": cfg.ao.seed,
        "overrides": list(overrides),
        "config_file": config_file,
        "created": stamp,
    }
    (out / "run.json").write_text(json.dumps(meta, indent=2))
    res, counters = evaluate_ao(cfg, AO_VARIANTS[variant], episodes, eval_seed, progress=True)
    write_results(out / "evaluation", [(variant, res)])
    summary = {
        **counters,
        "iterations": cfg.ao.iterations,
        "restarts": cfg.ao.restarts,
    }
    (out / "counters.json").write_text(json.dumps(summary, indent=2))
    m, h = res.mean_ci
    print(f"{variant}: SEE {m:.1f} ± {h:.1f} bit/J over {len(res.seeds)} missions (95 % CI)")
    print(
        f"per slot: {summary['inference_s_per_slot'] * 1e3:.0f} ms, "
        f"{summary['multiplications_per_slot']:.3g} multiplications; "
        f"{summary['acquisitions_per_mission']:.0f} CSI acquisitions per mission"
    )
    print(f"results in {out}/")
    return res, summary
