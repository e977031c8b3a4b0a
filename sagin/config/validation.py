"""The one validation convention of the configuration: a :class:`ConfigError` naming the dotted
key and the reason, raised by the ``_validate`` of each dataclass through these checks.
Nothing is clamped."""

from __future__ import annotations

import math


class ConfigError(ValueError):
    """An invalid configuration; the message names the dotted key and the reason."""


def _require(cond: bool, key: str, reason: str) -> None:
    if not cond:
        raise ConfigError(f"{key}: {reason}")


def _finite(key: str, value: float) -> None:
    _require(math.isfinite(value), key, f"must be finite, got {value!r}")


def _within(key: str, value: float, lo: float, hi: float, unit: str) -> None:
    """A physical value in the range where the model's arithmetic holds (no overflow to inf or
    NaN rewards downstream): finite and in ``[lo, hi]``."""
    _finite(key, value)
    _require(lo <= value <= hi, key, f"must be in [{lo:g}, {hi:g}] {unit}, got {value!r}")


def _positive(key: str, value: float) -> None:
    _finite(key, value)
    _require(value > 0, key, f"must be > 0, got {value!r}")


def _non_negative(key: str, value: float) -> None:
    _finite(key, value)
    _require(value >= 0, key, f"must be >= 0, got {value!r}")
