"""A run's configuration against the one its spec resolves to now.

A spec names a profile and overrides, not the profile's values; a run folder keeps the values
it ran with (``config.yaml``). These functions say where the two differ in a key that can
change the run's result, so that a run under a profile's earlier defaults is neither skipped,
reused, resumed nor aggregated as if it were a run of today's spec.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, cast

from sagin.config import differing_keys
from sagin.experiments.methods import is_baseline
from sagin.experiments.registry import RunSpec

__all__ = [
    "config_differences",
    "config_drift",
    "read_config",
    "resolved_config",
    "uses_maddpg",
]


def read_config(run_dir: Path) -> dict[str, Any]:
    """A run's ``config.yaml`` as :func:`~sagin.config.to_dict` of the loaded configuration:
    keys added to the project since the run took their defaults, as when it is loaded.

    :raises ValueError: the file does not load (naming it).
    """
    from sagin.config import ConfigError, load_config_file, to_dict

    try:
        return cast(dict[str, Any], to_dict(load_config_file(run_dir / "config.yaml")))
    except ConfigError as exc:  # it names the file
        raise ValueError(f"does not load: {exc}") from None


def config_differences(
    spec: RunSpec, a: dict[str, Any], b: dict[str, Any]
) -> list[tuple[str, Any, Any]]:
    """``(dotted key, value in a, value in b)`` where two resolved configurations of runs of
    ``spec``'s kind differ in a key that can change its result: a baseline (AO, greedy,
    bound) does not read ``train.*`` (a probe does: it counts the training's acquisitions),
    only MADDPG reads ``maddpg.*``, and ``ao.seed`` is the run's own seed (the AO runner
    writes it)."""
    ignored: list[str] = ["ao.seed"]
    baseline = is_baseline(spec.kind)
    if baseline:
        ignored.append("train.")
    if baseline or not uses_maddpg(spec.variant):
        ignored.append("maddpg.")
    return [
        (key, x, y)
        for key, x, y in differing_keys(a, b)
        if not any(key == i or (i.endswith(".") and key.startswith(i)) for i in ignored)
    ]


def uses_maddpg(variant: str) -> bool:
    """Whether a learned variant trains with MADDPG (an unknown one counts as if it did)."""
    from sagin.variants import VARIANTS

    return variant not in VARIANTS or VARIANTS[variant].algorithm == "maddpg"


def resolved_config(spec: RunSpec) -> dict[str, Any]:
    """The configuration ``spec`` resolves to today (profile, then its overrides), as the
    ``config.yaml`` its run writes."""
    from sagin.config import load_config, to_dict

    extra = []
    args = list(spec.train_args)
    for i, arg in enumerate(args):  # train.py's flag for train.episodes; the last one wins
        if arg == "--episodes" and i + 1 < len(args):
            extra.append(f"train.episodes={args[i + 1]}")
        elif arg.startswith("--episodes="):
            extra.append(f"train.episodes={arg.split('=', 1)[1]}")
    if spec.kind == "ao":  # the AO runner passes the run's seed as AO's own (--seed)
        extra.append(f"ao.seed={spec.seed}")
    return cast(dict[str, Any], to_dict(load_config(spec.profile, None, [*spec.overrides, *extra])))


def config_drift(spec: RunSpec, run_dir: Path) -> list[str]:
    """Where a finished run's ``config.yaml`` differs from :func:`resolved_config` of its
    spec, as ``key: was (now ...)`` strings; empty when they agree or it has no file.

    The spec names the profile and the overrides, not the profile's values: a run finished
    before a profile's defaults changed has the same spec as a new one, and must neither be
    skipped nor reused as if it were one. Keys added since (absent from the file) take
    their defaults, as when the file is loaded.
    """
    path = run_dir / "config.yaml"
    if not path.is_file():
        return []
    try:
        have = read_config(run_dir)
    except ValueError as exc:
        return [str(exc)]
    drift = [
        f"{key}: {was!r} (now {now!r})"
        for key, was, now in config_differences(spec, have, resolved_config(spec))
    ]
    # config_differences ignores ao.seed (an AO arm's seeds differ in it); a run's own must
    # be its spec's seed, or the folder holds another seed's run.
    stored_seed = have.get("ao", {}).get("seed")
    if spec.kind == "ao" and stored_seed != spec.seed:
        drift.append(f"ao.seed: {stored_seed!r} (now {spec.seed!r}, the run's seed)")
    return drift
