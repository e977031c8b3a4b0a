"""PNG figures of an experiment: mean curves with 95 % CI bands over seeds (matplotlib, Agg).

The figures take plain data (bands, summary rows, titles), so plotting knows nothing of the
experiment registry: ``level_kinds`` names the run kinds without training (AO, heuristics,
bounds), drawn as horizontal levels and orange bars.
"""

from __future__ import annotations

import math
from collections.abc import Collection
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from sagin.stats import Band

__all__ = ["curves_figure", "final_figure", "training_figure"]


def _draw(ax: Any, b: Band, label: str, color: Any) -> None:
    ax.plot(b.x, b.mean, label=label, color=color, lw=1.4)
    ax.fill_between(b.x, b.mean - b.half, b.mean + b.half, color=color, alpha=0.2, lw=0)


def curves_figure(
    bands: dict[tuple[str, str], Band],
    rows: list[dict[str, Any]],
    path: Path,
    title: str,
    level_kinds: Collection[str],
) -> Path:
    """SEE vs training episode: (a) evaluation on the true channel, (b) training missions.

    Learned arms are curves with bands; arms of ``level_kinds`` (no training: AO) are
    horizontal levels at their final SEE with its band, over the whole episode range.
    """
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), sharey=False)
    colors = plt.get_cmap("tab10")
    x_max = max((float(b.x.max()) for b in bands.values()), default=1.0)
    for i, row in enumerate(rows):
        label, color = row["label"], colors(i % 10)
        for ax, metric in zip(axes, ("eval_see_bpj", "train_see_bpj"), strict=True):
            b = bands.get((label, metric))
            if b is not None:
                _draw(ax, b, label, color)
            elif row["kind"] in level_kinds and math.isfinite(row["see_mean_bpj"]):
                m, h = row["see_mean_bpj"], row["see_ci95_bpj"]
                ax.plot([0, x_max], [m, m], ls="--", color=color, lw=1.2, label=label)
                ax.fill_between([0, x_max], m - h, m + h, color=color, alpha=0.12, lw=0)
    # Axes fit the means (and AO levels), not the bands: with 3 seeds a Student-t band is
    # 4.3 standard errors wide, and one collapsed seed would squash every curve. SEE >= 0.
    for ax in axes:
        means = [y for line in ax.get_lines() for y in np.asarray(line.get_ydata(), float)]
        finite = [y for y in means if np.isfinite(y)]
        if finite:
            lo, hi = min(finite), max(finite)
            pad = 0.15 * (hi - lo) or 0.05 * abs(hi) or 1.0
            ax.set_ylim(max(0.0, lo - pad), hi + pad)
    axes[0].set_title("evaluation on the true channel (deterministic policy)")
    axes[1].set_title("training missions (moving average)")
    for ax in axes:
        ax.set_xlabel("training episode")
        ax.set_ylabel("SEE [bit/J]")
        ax.grid(alpha=0.3)
    if axes[0].get_legend_handles_labels()[0]:
        axes[0].legend(fontsize=7, loc="lower right")
    fig.suptitle(f"{title} (mean, 95 % CI over seeds)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def final_figure(
    rows: list[dict[str, Any]], path: Path, paper_ref: str, level_kinds: Collection[str]
) -> Path:
    """Final SEE of every arm with its 95 % CI over seeds."""
    rows = [r for r in rows if math.isfinite(r["see_mean_bpj"])]
    fig, ax = plt.subplots(figsize=(max(5.0, 0.9 * len(rows) + 2), 4.2))
    x = np.arange(len(rows))
    colors = ["tab:orange" if r["kind"] in level_kinds else "tab:blue" for r in rows]
    ax.bar(
        x,
        [r["see_mean_bpj"] for r in rows],
        yerr=[r["see_ci95_bpj"] for r in rows],
        color=colors,
        capsize=4,
    )
    ax.set_xticks(x, [f"{r['label']}\n({r['seeds']} seeds)" for r in rows], rotation=30,
                  ha="right", fontsize=8)  # fmt: skip
    ax.set_ylabel("final SEE [bit/J]")
    ax.set_title(f"{paper_ref}: final SEE (mean, 95 % CI over seeds)")
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def training_figure(bands: dict[tuple[str, str], Band], path: Path, title: str) -> Path:
    """Fig. fig3: episode return, SEE and critic loss of each arm vs training episode."""
    panels = (
        ("episode_return", "episode return (mean over UAVs)"),
        ("train_see_bpj", "SEE [bit/J]"),
        ("value_loss", "critic loss"),
    )
    fig, axes = plt.subplots(1, 3, figsize=(14, 4))
    colors = plt.get_cmap("tab10")
    labels = list(dict.fromkeys(label for label, _ in bands))
    for i, label in enumerate(labels):
        for ax, (metric, ylabel) in zip(axes, panels, strict=True):
            b = bands.get((label, metric))
            if b is not None:
                _draw(ax, b, f"{label} (training)" if metric == "train_see_bpj" else label,
                      colors(i % 10))  # fmt: skip
            ax.set_ylabel(ylabel)
        ev = bands.get((label, "eval_see_bpj"))
        if ev is not None:
            _draw(axes[1], ev, f"{label} (evaluation, true channel)", colors((i + 1) % 10))
    for ax in axes:
        ax.set_xlabel("training episode")
        ax.grid(alpha=0.3)
    if axes[1].get_legend_handles_labels()[0]:
        axes[1].legend(fontsize=7)
    fig.suptitle(f"{title} (mean, 95 % CI over seeds)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
