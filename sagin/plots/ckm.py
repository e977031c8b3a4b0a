"""Figures of the channel knowledge map: one feature's map beside its error (the project's
style, PNG and PDF; :mod:`sagin.plots.style`)."""

from __future__ import annotations

import re
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from sagin.ckm.features import path_features
from sagin.ckm.map import ChannelKnowledgeMap
from sagin.phy import channel
from sagin.phy.scenario import GBS, Scenario
from sagin.plots import style

__all__ = ["feature_label", "plot_map_error"]

_FEATURES = {
    "gain_db": ("channel gain", "dB"),
    "fraction": ("power share of path {l}", "-"),
    "excess_m": ("excess length of path {l}", "m"),
    "aod_x": ("departure direction of path {l}, x", "-"),
    "aod_y": ("departure direction of path {l}, y", "-"),
    "aod_z": ("departure direction of path {l}, z", "-"),
    "aoa_x": ("arrival direction of path {l}, x", "-"),
    "aoa_y": ("arrival direction of path {l}, y", "-"),
}


def feature_label(feature: str) -> tuple[str, str]:
    """(words, unit) of a map feature name such as ``excess_m[1]`` (paths counted from 1)."""
    m = re.fullmatch(r"(\w+?)(?:\[(\d+)\])?", feature)
    if m is None or m.group(1) not in _FEATURES:
        return feature, "-"
    words, unit = _FEATURES[m.group(1)]
    return words.format(l=int(m.group(2)) + 1 if m.group(2) else ""), unit


def plot_map_error(
    scenario: Scenario,
    ckm: ChannelKnowledgeMap,
    path: Path,
    feature: str = "gain_db",
    bs: int = GBS,
) -> Path:
    """One feature's map of BS ``bs`` (left) and its error against the true channel (right);
    returns the PNG's path (a PDF is written beside it)."""
    gx, gy = ckm.grid_x_m, ckm.grid_y_m
    xx, yy = np.meshgrid(gx, gy)
    i = ckm.feature_names.index(feature)
    est = ckm.features[bs, i]
    true = path_features(channel.a2g_paths(scenario, bs, np.stack([xx, yy], -1)))[..., i]
    words, unit = feature_label(feature)
    name = scenario.names[bs]
    with style.context():
        fig, axes = plt.subplots(1, 2, figsize=(style.DOUBLE_COLUMN[0], 3.0), layout="constrained")
        extent = (gx[0], gx[-1], gy[0], gy[-1])
        im0 = axes[0].imshow(est, origin="lower", extent=extent, cmap="viridis")
        axes[0].set_title(f"{name}: {words}, map (Kriging)")
        fig.colorbar(im0, ax=axes[0], label=f"{words} [{unit}]")
        err = est - true
        lim = float(np.max(np.abs(err))) or 1.0
        im1 = axes[1].imshow(err, origin="lower", extent=extent, cmap="RdBu_r", vmin=-lim, vmax=lim)
        rmse = float(np.sqrt(np.mean(err**2)))
        axes[1].set_title(f"map - truth (RMSE {rmse:.3g} {unit})")
        fig.colorbar(im1, ax=axes[1], label=f"error [{unit}]")
        bs_xy = scenario.a2g_positions_m[bs, :2]
        for ax in axes:
            ax.plot(*bs_xy, "k^", ms=7, label=name)
            ax.set_xlabel("x (east) [m]")
            ax.set_ylabel("y (north) [m]")
            ax.grid(False)
        axes[0].legend(loc="upper right", frameon=True)
        out = style.save(fig, path)
        plt.close(fig)
    return out
