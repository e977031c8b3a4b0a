"""The memory a configuration needs, estimated before a run starts so that one too large for the
machine is refused naming the key that drives it, rather than dying with ``MemoryError``."""

from __future__ import annotations

import os

from sagin.config.run import Config
from sagin.config.validation import ConfigError

MEMORY_BASE_BYTES = 600 * 2**20
"""Resident memory of a run before its configuration-dependent arrays (Python, torch, the
CKM), above a paper-profile training process's (measured in docs/PERFORMANCE.md)."""
MEMORY_PER_REALIZATION_UAV_BYTES = 1024
"""Working set of one slot's link layer per fast-fading realization and UAV, the measured one
(docs/PERFORMANCE.md) with margin."""
MEMORY_PER_SLOT_SATELLITE_BYTES = 4096
"""Ephemerides and their derived geometry per slot instant and satellite, the measured one
(docs/PERFORMANCE.md) with margin."""


def estimated_memory_bytes(cfg: Config) -> dict[str, int]:
    """The configuration-dependent memory of a run, by the key that drives each term [B]."""
    sc = cfg.scenario
    return {
        "base": MEMORY_BASE_BYTES,
        "scenario.channel.num_realizations": MEMORY_PER_REALIZATION_UAV_BYTES
        * sc.channel.num_realizations
        * sc.uav.count,
        "scenario.mission.num_slots": MEMORY_PER_SLOT_SATELLITE_BYTES
        * (sc.mission.num_slots + 1)
        * max(1, sc.leo.count),
    }


def _machine_memory_bytes() -> int | None:
    try:
        return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):  # not POSIX: no check
        return None


def check_memory(cfg: Config, available: int | None = None) -> None:
    """Refuse a configuration whose estimated memory exceeds 90 % of the machine's, naming the
    key of the largest term and the sizes, rather than let the run die with ``MemoryError`` at
    its first step."""
    have = _machine_memory_bytes() if available is None else available
    if have is None:
        return
    terms = estimated_memory_bytes(cfg)
    need = sum(terms.values())
    if need > 0.9 * have:
        key = max((k for k in terms if k != "base"), key=terms.__getitem__)
        raise ConfigError(
            f"{key}: this configuration needs about {need / 2**30:.1f} GiB "
            f"({terms[key] / 2**30:.1f} GiB from this key), more than 90 % of this machine's "
            f"{have / 2**30:.1f} GiB"
        )
