"""Statistics of the reported numbers: means and Student-t 95 % confidence intervals, over
missions (one run) or over seeds (curves of an experiment, :class:`Band`)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray
from scipy import stats

__all__ = ["Band", "band", "mean_ci95", "moving_average"]


def mean_ci95(x: Sequence[float] | NDArray[np.float64]) -> tuple[float, float]:
    """Mean and half-width of the Student-t 95 % confidence interval (0 for one sample)."""
    a = np.asarray(x, dtype=np.float64)
    if a.size < 2:
        return float(a.mean()), 0.0
    half = stats.t.ppf(0.975, a.size - 1) * a.std(ddof=1) / math.sqrt(a.size)
    return float(a.mean()), float(half)


class Band(NamedTuple):
    """Mean and 95 % CI half-width across seeds at each x."""

    x: NDArray[np.float64]
    mean: NDArray[np.float64]
    half: NDArray[np.float64]
    n: NDArray[np.int64]
    """Seeds with a value at each x."""


def band(x: NDArray[np.float64], rows: Sequence[tuple[NDArray[Any], NDArray[Any]]]) -> Band:
    """Mean and Student-t 95 % CI over seeds of curves ``(x_s, y_s)`` aligned on ``x``.

    :param x: (X,) the union of the curves' x values (sorted).
    :param rows: one ``(x_s, y_s)`` per seed; NaN values are missing.
    """
    mat = np.full((len(rows), len(x)), np.nan)
    index = {float(v): i for i, v in enumerate(x)}
    for s, (xs, ys) in enumerate(rows):
        for xv, yv in zip(xs, ys, strict=True):
            mat[s, index[float(xv)]] = yv
    ok = np.isfinite(mat)
    n = ok.sum(axis=0)
    safe = np.where(ok, mat, 0.0)
    mean = np.where(n > 0, safe.sum(axis=0) / np.maximum(n, 1), np.nan)
    dev = np.where(ok, mat - mean, 0.0)
    var = (dev**2).sum(axis=0) / np.maximum(n - 1, 1)
    tq = stats.t.ppf(0.975, np.maximum(n - 1, 1))
    half = np.where(n >= 2, tq * np.sqrt(var / np.maximum(n, 1)), 0.0)
    return Band(np.asarray(x, np.float64), mean, half, n.astype(np.int64))


def moving_average(y: NDArray[np.float64], window: int) -> NDArray[np.float64]:
    """Trailing mean over the last ``window`` finite values (shorter at the start)."""
    y = np.asarray(y, np.float64)
    ok = np.isfinite(y)
    c = np.concatenate([[0.0], np.cumsum(np.where(ok, y, 0.0))])
    k = np.concatenate([[0], np.cumsum(ok)])
    idx = np.arange(1, len(y) + 1)
    lo = np.maximum(idx - window, 0)
    cnt = k[idx] - k[lo]
    return np.where(cnt > 0, (c[idx] - c[lo]) / np.maximum(cnt, 1), np.nan)
