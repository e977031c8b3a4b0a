"""Statistics of the reported numbers.

* Means and Student-t 95 % confidence intervals, over missions (one run) or over seeds (curves
  of an experiment, :class:`Band`).
* The robust summaries the RL-evaluation literature recommends beside them (Agarwal et al.,
  "Deep RL at the edge of the statistical precipice", NeurIPS 2021; Gorsane et al., "Towards a
  standardised performance evaluation protocol for cooperative MARL", NeurIPS 2022), on a score
  matrix ``(S seeds, K missions)`` per arm: :func:`iqm` (interquartile mean),
  :func:`hierarchical_bootstrap_ci`, :func:`probability_of_improvement` (``P(X > Y)`` per
  mission, averaged over missions) and :func:`iqm_ratio` (one method's IQM over another's).

Which bootstrap. rliable's *stratified* bootstrap (:func:`stratified_bootstrap_ci`, seeds
resampled independently within each column) assumes the runs of different columns are
independent, as they are for tasks each trained on their own. Here every mission of a seed is
flown by the same trained policy, so a seed's luck is shared across its row; resampling per
column would average it away and give intervals far narrower than the seed-to-seed spread
(``docs/PERFORMANCE.md`` has the figures of one experiment). The reported intervals therefore
resample hierarchically: seeds (whole rows) first, then missions
(the same resampled missions for every seed, so paired comparisons stay paired).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import stats

__all__ = [
    "Band",
    "BootstrapCI",
    "band",
    "hierarchical_bootstrap_ci",
    "iqm",
    "iqm_ratio",
    "mean_ci95",
    "moving_average",
    "probability_of_improvement",
    "stratified_bootstrap_ci",
]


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


# ---------------------------------------------------------------------------- robust summaries


class BootstrapCI(NamedTuple):
    """A point estimate with its bootstrap confidence interval."""

    estimate: float
    low: float
    high: float


def iqm(x: ArrayLike, axis: int | None = None) -> NDArray[np.float64] | float:
    """Interquartile mean: the mean of the middle 50 % of the values (25 % trimmed from each
    end, :func:`scipy.stats.trim_mean`); over all values when ``axis`` is None."""
    a = np.asarray(x, dtype=np.float64)
    if axis is None:
        return float(stats.trim_mean(a.ravel(), 0.25))
    return np.asarray(stats.trim_mean(a, 0.25, axis=axis), dtype=np.float64)


def _columns(scores: ArrayLike, name: str) -> NDArray[np.float64]:
    a = np.asarray(scores, dtype=np.float64)
    if a.ndim != 2 or a.shape[0] < 1 or a.shape[1] < 1:
        raise ValueError(f"{name}: a (seeds, missions) matrix is needed, got shape {a.shape}")
    if not np.isfinite(a).all():
        raise ValueError(f"{name}: non-finite scores")
    return a


def stratified_bootstrap_ci(
    scores: ArrayLike,
    statistic: str = "iqm",
    confidence: float = 0.95,
    n_resamples: int = 2000,
    seed: int = 0,
) -> BootstrapCI:
    """``statistic`` (``"iqm"`` or ``"mean"``) of a ``(S, K)`` score matrix (S seeds, K
    missions) with its stratified bootstrap percentile interval: each bootstrap draws S seeds
    with replacement independently for every mission (rliable's stratification by task).

    With one seed the interval has zero width (nothing to resample).
    """
    a = _columns(scores, "scores")
    reduce = {"iqm": iqm, "mean": None}
    if statistic not in reduce:
        raise ValueError(f"statistic must be 'iqm' or 'mean', got {statistic!r}")

    def stat(*cols: NDArray[np.float64], axis: int = -1) -> NDArray[np.float64]:
        stacked = np.concatenate(cols, axis=axis)
        if statistic == "mean":
            return np.asarray(stacked.mean(axis=axis))
        return np.asarray(iqm(stacked, axis=axis))

    estimate = float(np.asarray(stat(*a.T[:, None, :], axis=-1)).ravel()[0])
    if a.shape[0] < 2:
        return BootstrapCI(estimate, estimate, estimate)
    res = stats.bootstrap(
        tuple(a.T),
        stat,
        n_resamples=n_resamples,
        confidence_level=confidence,
        method="percentile",
        vectorized=True,
        rng=np.random.default_rng(seed),
    )
    ci = res.confidence_interval
    return BootstrapCI(estimate, float(ci.low), float(ci.high))


def _poi(x: NDArray[np.float64], y: NDArray[np.float64]) -> NDArray[np.float64]:
    """Mann-Whitney ``P(X > Y) + P(X = Y) / 2`` along the last axis of ``(..., S)`` and
    ``(..., S')``."""
    gt = (x[..., :, None] > y[..., None, :]).mean(axis=(-2, -1))
    eq = (x[..., :, None] == y[..., None, :]).mean(axis=(-2, -1))
    return gt + 0.5 * eq


def probability_of_improvement(
    x: ArrayLike,
    y: ArrayLike,
    confidence: float = 0.95,
    n_resamples: int = 2000,
    seed: int = 0,
) -> BootstrapCI:
    """Probability that a run of method X scores above a run of method Y on a mission,
    averaged over the K missions both were evaluated on (``x`` (S, K), ``y`` (S', K)), with
    its hierarchical bootstrap percentile interval (each method's seeds resampled as whole
    rows, then the shared missions). 0.5 means no difference; ties count half."""
    a, b, xa, yb = _paired_resamples(x, y, n_resamples, seed)
    estimate = float(_poi(a.T, b.T).mean())
    lo, hi = _percentile_ci(
        _poi(np.swapaxes(xa, 1, 2), np.swapaxes(yb, 1, 2)).mean(axis=1), confidence
    )
    return BootstrapCI(estimate, lo, hi)


def iqm_ratio(
    x: ArrayLike,
    y: ArrayLike,
    confidence: float = 0.95,
    n_resamples: int = 2000,
    seed: int = 0,
) -> BootstrapCI:
    """``iqm(x) / iqm(y)`` of two methods' score matrices on the same K missions (``x`` (S, K),
    ``y`` (S', K)), with the hierarchical bootstrap interval of
    :func:`probability_of_improvement`: each method's seeds resampled as whole rows, the
    shared missions resampled once for both. A claim such as "1.10x the baseline" is read
    against this interval."""
    a, b, xa, yb = _paired_resamples(x, y, n_resamples, seed)
    estimate = float(iqm(a)) / float(iqm(b))
    flat = (n_resamples, -1)
    ratios = np.asarray(iqm(xa.reshape(flat), axis=1)) / np.asarray(iqm(yb.reshape(flat), axis=1))
    lo, hi = _percentile_ci(ratios, confidence)
    return BootstrapCI(estimate, lo, hi)


def _paired_resamples(
    x: ArrayLike, y: ArrayLike, n_resamples: int, seed: int
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Two methods' ``(S, K)`` and ``(S', K)`` score matrices and their hierarchical
    resamples ``(B, S, K)``, ``(B, S', K)``: each method's seeds drawn as whole rows, the
    shared missions drawn once for both (paired)."""
    a, b = _columns(x, "x"), _columns(y, "y")
    if a.shape[1] != b.shape[1]:
        raise ValueError(f"x and y need the same missions, got {a.shape[1]} and {b.shape[1]}")
    rng = np.random.default_rng(seed)
    ra, rk = _hierarchical_indices(rng, n_resamples, a.shape[0], a.shape[1])
    rb = rng.integers(0, b.shape[0], (n_resamples, b.shape[0]))
    return a, b, a[ra[:, :, None], rk[:, None, :]], b[rb[:, :, None], rk[:, None, :]]


def _hierarchical_indices(
    rng: np.random.Generator, n_resamples: int, seeds: int, missions: int
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """(B, S) resampled seeds and (B, K) resampled missions."""
    return (
        rng.integers(0, seeds, (n_resamples, seeds)),
        rng.integers(0, missions, (n_resamples, missions)),
    )


def _percentile_ci(values: NDArray[np.float64], confidence: float) -> tuple[float, float]:
    tail = 100 * (1 - confidence) / 2
    lo, hi = np.percentile(values, [tail, 100 - tail])
    return float(lo), float(hi)


def hierarchical_bootstrap_ci(
    scores: ArrayLike,
    statistic: str = "iqm",
    confidence: float = 0.95,
    n_resamples: int = 2000,
    seed: int = 0,
) -> BootstrapCI:
    """``statistic`` (``"iqm"`` or ``"mean"``) of a ``(S, K)`` score matrix with its two-level
    bootstrap percentile interval: S seeds (whole rows) drawn with replacement, then K missions
    drawn with replacement (see the module docstring for why not per column). With one seed
    only the missions are resampled."""
    a = _columns(scores, "scores")
    if statistic not in ("iqm", "mean"):
        raise ValueError(f"statistic must be 'iqm' or 'mean', got {statistic!r}")
    s, k = a.shape
    rs, rk = _hierarchical_indices(np.random.default_rng(seed), n_resamples, s, k)
    boot = a[rs[:, :, None], rk[:, None, :]].reshape(n_resamples, -1)  # (B, S * K)
    if statistic == "mean":
        estimate, values = float(a.mean()), boot.mean(axis=1)
    else:
        estimate, values = float(iqm(a)), np.asarray(iqm(boot, axis=1))
    lo, hi = _percentile_ci(values, confidence)
    return BootstrapCI(estimate, lo, hi)
