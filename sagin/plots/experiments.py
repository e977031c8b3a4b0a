"""Figures of an experiment: mean curves with 95 % CI bands over seeds, final SEE as points
with intervals (matplotlib, Agg; the project's style, PNG and PDF, :mod:`sagin.plots.style`).

The figures take plain data (bands, summary rows, titles), so plotting knows nothing of the
experiment registry: ``level_kinds`` names the run kinds without training (AO, heuristics,
bounds), drawn as horizontal levels. Legends and ticks use the paper's names
(:func:`sagin.names.display_name`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Collection
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from sagin.names import display_name, sweep_value
from sagin.plots import style
from sagin.stats import Band

__all__ = [
    "budget_figure",
    "channel_figure",
    "curves_figure",
    "final_figure",
    "training_figure",
]

SEE_LABEL = "SEE [bit/J]"


def _draw(ax: Any, b: Band, label: str, color: Any) -> None:
    ax.plot(b.x, b.mean, label=label, color=color)
    ax.fill_between(b.x, b.mean - b.half, b.mean + b.half, color=color, alpha=0.18, lw=0)


def _fit_means(ax: Any) -> None:
    """Axes fit the means (and levels), not the bands: with 3 seeds a Student-t band is 4.3
    standard errors wide, and one collapsed seed would squash every curve. SEE >= 0."""
    means = [y for line in ax.get_lines() for y in np.asarray(line.get_ydata(), float)]
    finite = [y for y in means if np.isfinite(y)]
    if finite:
        lo, hi = min(finite), max(finite)
        pad = 0.15 * (hi - lo) or 0.05 * abs(hi) or 1.0
        ax.set_ylim(max(0.0, lo - pad), hi + pad)


def curves_figure(
    bands: dict[tuple[str, str], Band],
    rows: list[dict[str, Any]],
    path: Path,
    title: str,
    level_kinds: Collection[str],
) -> Path:
    """SEE vs training episode: (a) evaluation on the true channel, (b) training missions.

    Learned arms are curves with bands; arms of ``level_kinds`` (no training: AO) are dashed
    horizontal levels at their final SEE with its band, over the whole episode range.
    """
    with style.context():
        fig, axes = plt.subplots(1, 2, figsize=(style.DOUBLE_COLUMN[0], 3.0), sharey=False)
        x_max = max((float(b.x.max()) for b in bands.values()), default=1.0)
        for i, row in enumerate(rows):
            label, color = display_name(row["label"]), style.color(i)
            for ax, metric in zip(axes, ("eval_see_bpj", "train_see_bpj"), strict=True):
                b = bands.get((row["label"], metric))
                if b is not None:
                    _draw(ax, b, label, color)
                elif row["kind"] in level_kinds and math.isfinite(row["see_mean_bpj"]):
                    m, h = row["see_mean_bpj"], row["see_ci95_bpj"]
                    ax.plot([0, x_max], [m, m], ls="--", color=color, label=label)
                    ax.fill_between([0, x_max], m - h, m + h, color=color, alpha=0.1, lw=0)
        for ax, name in zip(
            axes, ("(a) evaluation, true channel", "(b) training missions (moving avg.)"),
            strict=True,
        ):  # fmt: skip
            _fit_means(ax)
            ax.set_title(name)
            ax.set_xlabel("training episode")
            ax.set_ylabel(SEE_LABEL)
            style.si_ticks(ax.yaxis)
        handles, labels = axes[0].get_legend_handles_labels()
        if handles:
            fig.legend(handles, labels, loc="outside lower center", ncols=min(3, len(labels)))
        fig.suptitle(f"{title} (mean, 95 % CI over seeds)")
        fig.set_layout_engine("constrained")
        out = style.save(fig, path)
        plt.close(fig)
    return out


def final_figure(
    rows: list[dict[str, Any]], path: Path, paper_ref: str, level_kinds: Collection[str]
) -> Path:
    """Final SEE of every arm: its mean over seeds with the 95 % CI as an interval, one row
    per arm (a dot-and-interval plot: the axis fits the values, not zero)."""
    rows = [r for r in rows if math.isfinite(r["see_mean_bpj"])]
    with style.context():
        fig, ax = plt.subplots(figsize=(style.SINGLE_COLUMN[0] + 1.0, 0.35 * len(rows) + 1.0))
        y = np.arange(len(rows))[::-1]
        for yi, r in zip(y, rows, strict=True):
            c = style.color(1) if r["kind"] in level_kinds else style.color(0)
            ax.errorbar(r["see_mean_bpj"], yi, xerr=r["see_ci95_bpj"], fmt="o", color=c,
                        capsize=3)  # fmt: skip
        ax.set_yticks(y, [f"{display_name(r['label'])} ({r['seeds']} seeds)" for r in rows])
        ax.set_xlabel(f"final {SEE_LABEL}")
        style.si_ticks(ax.xaxis)
        ax.grid(axis="y", visible=False)
        kinds = {r["kind"] in level_kinds for r in rows}
        proxies = [
            ax.errorbar([], [], fmt="o", color=style.color(int(level)), label=name)
            for level, name in ((False, "learned"), (True, "optimization / heuristic"))
            if level in kinds
        ]
        if len(proxies) > 1:
            ax.legend(loc="best")
        ax.set_title(f"{paper_ref}: final SEE (mean, 95 % CI over seeds)")
        out = style.save(fig, path)
        plt.close(fig)
    return out


def sweep_figure(rows: list[dict[str, Any]], path: Path, title: str) -> Path:
    """Fig. 5: final SEE against the swept value (mean, 95 % CI over seeds, joined in the
    order of the values); a learning rate on a log axis."""
    pts = []
    for r in rows:
        sv = sweep_value(r["label"])
        if sv is not None and math.isfinite(r["see_mean_bpj"]):
            pts.append((float(sv[1]), r["see_mean_bpj"], r["see_ci95_bpj"], r["seeds"], sv[0]))
    if not pts:
        raise ValueError("no finished sweep arm (labels such as lr=1e-3) to plot")
    pts.sort()
    x, m, h, seeds, names = (list(t) for t in zip(*pts, strict=True))
    with style.context():
        fig, ax = plt.subplots(figsize=style.SINGLE_COLUMN)
        n = f"{seeds[0]}" if min(seeds) == max(seeds) else f"{min(seeds)}-{max(seeds)}"
        ax.errorbar(x, m, yerr=h, fmt="o-", color=style.color(0), capsize=3,
                    label=f"MAPPO-RBHR-CKM ({n} seeds)")  # fmt: skip
        if names[0] == "learning rate":
            ax.set_xscale("log")
        ax.set_xticks(x, [f"{v:g}" for v in x])
        ax.minorticks_off()
        ax.set_xlabel(names[0])
        ax.set_ylabel(f"final {SEE_LABEL}")
        style.si_ticks(ax.yaxis)
        ax.legend(loc="best")
        ax.set_title(f"{title}\n(mean, 95 % CI over seeds)")
        out = style.save(fig, path)
        plt.close(fig)
    return out


def training_figure(bands: dict[tuple[str, str], Band], path: Path, title: str) -> Path:
    """Fig. 3: episode return, SEE and critic loss of each arm vs training episode."""
    panels = (
        ("episode_return", "episode return (mean over UAVs)"),
        ("train_see_bpj", SEE_LABEL),
        ("value_loss", "critic loss"),
    )
    with style.context():
        fig, axes = plt.subplots(1, 3, figsize=(style.DOUBLE_COLUMN[0], 2.6))
        labels = list(dict.fromkeys(label for label, _ in bands))
        for i, label in enumerate(labels):
            name = display_name(label)
            for ax, (metric, ylabel) in zip(axes, panels, strict=True):
                b = bands.get((label, metric))
                if b is not None:
                    _draw(ax, b, f"{name} (training)" if metric == "train_see_bpj" else name,
                          style.color(i))  # fmt: skip
                ax.set_ylabel(ylabel)
            ev = bands.get((label, "eval_see_bpj"))
            if ev is not None:
                _draw(axes[1], ev, f"{name} (evaluation, true channel)", style.color(i + 1))
        style.si_ticks(axes[1].yaxis)
        for ax in axes:
            ax.set_xlabel("training episode")
        if axes[1].get_legend_handles_labels()[0]:
            axes[1].legend()
        fig.suptitle(f"{title} (mean, 95 % CI over seeds)")
        fig.set_layout_engine("constrained")
        out = style.save(fig, path)
        plt.close(fig)
    return out


def budget_figure(rows: list[dict[str, Any]], path: Path, title: str) -> Path:
    """An optimizer's SEE (mean, 95 % CI over seeds) against its decision time per slot (log
    axis), one line per method through its budgets in order of time, each point marked
    ``R x I``."""
    by_method: dict[str, list[dict[str, Any]]] = {}
    for r in rows:
        if r["seeds"] and math.isfinite(r["see_mean_bpj"]):
            name = display_name(r["variant"])
            if r.get("objective", "slot") != "slot":
                name += f", {r['objective']} SEE"
            by_method.setdefault(name, []).append(r)
    if not by_method:
        raise ValueError("no finished budget arm to plot")
    with style.context():
        fig, ax = plt.subplots(figsize=style.SINGLE_COLUMN)
        for i, (method, pts) in enumerate(by_method.items()):
            pts = sorted(pts, key=lambda r: r["inference_ms_per_slot"])
            x = [r["inference_ms_per_slot"] for r in pts]
            ax.errorbar(x, [r["see_mean_bpj"] for r in pts],
                        yerr=[r["see_ci95_bpj"] for r in pts], fmt="o-", capsize=3,
                        color=style.color(i), label=method)  # fmt: skip
            for r, xi in zip(pts, x, strict=True):
                ax.annotate(f"{r['restarts']}x{r['iterations']}", (xi, r["see_mean_bpj"]),
                            textcoords="offset points", xytext=(3, -9), fontsize=6)  # fmt: skip
        ax.set_xscale("log")
        ax.set_xlabel("decision time per slot [ms] (R restarts x I_ao iterations)")
        ax.set_ylabel(SEE_LABEL)
        style.si_ticks(ax.yaxis)
        ax.legend(loc="best")
        ax.set_title(f"{title}\n(mean, 95 % CI over seeds)")
        out = style.save(fig, path)
        plt.close(fig)
    return out


def channel_figure(
    static_rows: list[dict[str, Any]], pair_rows: list[dict[str, Any]], path: Path
) -> Path:
    """The channel-richness study against the number of paths L: (a) the best rigid-body
    shift's gain over the zero shift [dB], median with the interquartile range over positions
    and both A2G BSs, for the static channel (K does not enter) and ergodically for the static
    channel's shift at each K; (b) where runs exist, each with-MA method's SEE over its
    without-MA twin [%] (mean, 95 % CI over missions). Solid: the largest region D, dashed
    the others."""
    pooled = [r for r in static_rows if r["bs"] == "all"]
    if not pooled:
        raise ValueError("no static-gain rows (bs 'all') to plot")
    regions = sorted({r["region_wavelengths"] for r in pooled}, reverse=True)
    k_values = sorted({r["rician_k_db"] for r in pooled})
    have_pairs = any(r["missions"] for r in pair_rows)
    dash = {d: "-" if i == 0 else "--" for i, d in enumerate(regions)}

    def series(rows: list[dict[str, Any]], **match: Any) -> list[dict[str, Any]]:
        return sorted((r for r in rows if all(r[k] == v for k, v in match.items())),
                      key=lambda r: r["num_paths"])  # fmt: skip

    with style.context():
        fig, axes = plt.subplots(
            1, 2 if have_pairs else 1, figsize=style.DOUBLE_COLUMN if have_pairs else
            style.SINGLE_COLUMN, squeeze=False, layout="constrained")  # fmt: skip
        ax = axes[0, 0]
        curves: list[tuple[str, dict[str, Any]]] = []
        for d in regions:
            curves.append((f"static (any K), D = {d:g}λ", {"gain": "static",
                           "region_wavelengths": d, "rician_k_db": k_values[-1]}))  # fmt: skip
            for k in k_values:
                curves.append((f"ergodic, K = {k:g} dB, D = {d:g}λ", {"gain": "ergodic_map",
                               "region_wavelengths": d, "rician_k_db": k}))  # fmt: skip
        for i, (label, match) in enumerate(curves):
            pts = series(pooled, **match)
            if not pts:
                continue
            # side by side at each L, so that the IQR bars do not hide each other
            x = np.array([r["num_paths"] for r in pts], float) + 0.1 * (i - (len(curves) - 1) / 2)
            med = np.array([r["median_db"] for r in pts])
            err = [med - [r["q25_db"] for r in pts], np.array([r["q75_db"] for r in pts]) - med]
            per_d = 1 + len(k_values)
            ax.errorbar(x, med, yerr=err, fmt="o" if i < per_d else "^",
                        ls=dash[match["region_wavelengths"]], capsize=2,
                        color=style.color(i % per_d), label=label)  # fmt: skip
        ax.set_xticks(sorted({r["num_paths"] for r in pooled}))
        ax.set_xlabel("paths L")
        ax.set_ylabel("best shift over zero shift [dB]")
        top = max(r["q75_db"] for r in pooled)
        ax.set_ylim(0.0, 1.8 * top if top > 0 else 1.0)  # room for the legend above the bars
        ax.legend(loc="upper left", ncol=2, fontsize=6)
        ax.set_title("(a) best-shift gain, median and IQR")
        if have_pairs:
            ax = axes[0, 1]
            pairs = list(dict.fromkeys((r["with_ma"], r["without_ma"]) for r in pair_rows))
            j = 0
            for with_ma, without in pairs:
                for d in regions:
                    for k in k_values:
                        pts = [r for r in series(pair_rows, with_ma=with_ma,
                               region_wavelengths=d, rician_k_db=k) if r["missions"]]  # fmt: skip
                        if not pts:
                            continue
                        ax.errorbar([r["num_paths"] for r in pts],
                                    [r["paired_gain_pct"] for r in pts],
                                    yerr=[r["paired_gain_ci95_pct"] for r in pts], fmt="s",
                                    ls=dash[d], capsize=2, color=style.color(3 + j % 5),
                                    label=f"{display_name(with_ma)} / {display_name(without)}, "
                                    f"K = {k:g} dB, D = {d:g}λ")  # fmt: skip
                        j += 1
            ax.axhline(0.0, color="0.4", lw=0.6)
            ax.set_xticks(sorted({r["num_paths"] for r in pooled}))
            ax.set_xlabel("paths L")
            ax.set_ylabel("SEE with MA over without [%]")
            ax.legend(loc="best", fontsize=6)
            ax.set_title("(b) SEE with MA over without, 95 % CI")
        out = style.save(fig, path)
        plt.close(fig)
    return out


def _see_against(
    rows: list[dict[str, Any]],
    series: tuple[tuple[str, str, str], ...],
    x_of: Callable[[dict[str, Any]], float],
    path: Path,
    xlabel: str,
    title: str,
    xticks: list[float] | None = None,
    vline: float | None = None,
    xticklabels: list[str] | None = None,
) -> Path:
    """SEE of each of ``series`` (``(row prefix, legend label, matplotlib fmt)``) against
    ``x_of(row)``: the mean over seeds with its 95 % CI where there are several, the rows
    without a seed of a series left out (the sweeps beyond the paper)."""
    with style.context():
        fig, ax = plt.subplots(figsize=style.SINGLE_COLUMN)
        for i, (name, label, fmt) in enumerate(series):
            pts = [r for r in rows if r[f"{name}_seeds"]]
            if not pts:
                continue
            half = [0.0 if math.isnan(r[f"{name}_ci95_bpj"]) else r[f"{name}_ci95_bpj"]
                    for r in pts]  # fmt: skip
            ax.errorbar([x_of(r) for r in pts], [r[f"{name}_see_bpj"] for r in pts],
                        yerr=half, fmt=fmt, capsize=3, color=style.color(i),
                        label=label)  # fmt: skip
        if vline is not None:
            ax.axvline(vline, color="0.6", lw=0.6, ls=":")
        if xticks is not None:
            ax.set_xticks(xticks, labels=xticklabels)
        ax.set_xlabel(xlabel)
        ax.set_ylabel(SEE_LABEL)
        style.si_ticks(ax.yaxis)
        ax.legend(loc="best", fontsize=6)
        ax.set_title(title)
        out = style.save(fig, path)
        plt.close(fig)
    return out


def size_figure(rows: list[dict[str, Any]], base_uavs: int, path: Path) -> Path:
    """SEE against the swarm size U (``sweep-size``): AO-Joint-CSI, MAPPO-RBHR-CKM trained at
    U and the model trained at ``base_uavs`` flown at U (final models), each the mean over
    seeds with its 95 % CI where there are several."""
    series = (
        ("ao", "AO-Joint-CSI", "o-"),
        ("at_u_final", "MAPPO-RBHR-CKM trained at U", "o-"),
        ("moved_final", f"MAPPO-RBHR-CKM trained at U = {base_uavs}", "o-"),
    )
    return _see_against(
        rows,
        series,
        lambda r: r["num_uavs"],
        path,
        "UAVs U (capacities scaled with U)",
        "One policy for any swarm size\n(final models; mean, 95 % CI over seeds)",
        xticks=sorted(r["num_uavs"] for r in rows),
        vline=base_uavs,
    )


_MAP_AGE_SERIES = (
    ("ao", "AO-Joint-CSI", "o-"),
    ("csi", "MAPPO-RBHR-CSI", "s-"),
    ("ckm_aged", "MAPPO-RBHR-CKM, aged map", "^-"),
    ("ckm_remapped", "MAPPO-RBHR-CKM, remapped", "v--"),
    ("ckm_refreshed", "MAPPO-RBHR-CKM, online refresh", "D:"),
    ("ckm_perfect", "MAPPO-RBHR-CKM, map without error", "x-."),
)


def map_age_figure(rows: list[dict[str, Any]], path: Path, axis: str = "moved_fraction") -> Path:
    """SEE against the change since the map was measured (``sweep-map-age``): the share of
    scatterers moved (``axis="moved_fraction"``) or new blockers (``"new_blockers"``: against
    the share of the area they newly shadow, ``shadowed_share``, each tick also naming the
    count); AO-Joint-CSI, MAPPO-RBHR-CSI, and MAPPO-RBHR-CKM on its old map, on a map
    measured again and with the online refresh (final models; mean, 95 % CI over seeds where
    there are several)."""
    if axis == "new_blockers":
        ticks = sorted((100 * r["shadowed_share"], r["new_blockers"]) for r in rows)
        return _see_against(rows, _MAP_AGE_SERIES, lambda r: 100 * r["shadowed_share"], path,
                            "area newly shadowed [%] (new blockers)",
                            "A map that ages: new buildings\n(final models; mean, 95 % CI over "
                            "seeds)", xticks=[t for t, _n in ticks],
                            xticklabels=[f"{t:.0f}\n({n})" for t, n in ticks])  # fmt: skip
    return _see_against(rows, _MAP_AGE_SERIES, lambda r: 100 * r["moved_fraction"], path,
                        "scatterers moved since the map was measured [%]",
                        "A map that ages\n(final models; mean, 95 % CI over seeds)")  # fmt: skip


def churn_figure(rows: list[dict[str, Any]], trained_level: int, path: Path) -> Path:
    """SEE against the changing-swarm level k (``sweep-churn``: k UAVs take off late and k
    land early per mission): AO-Joint-CSI, MAPPO-RBHR-CKM trained on the whole swarm and
    trained at ``trained_level`` (final models; mean, 95 % CI over seeds where there are
    several)."""
    series = (
        ("ao", "AO-Joint-CSI", "o-"),
        ("whole_final", "MAPPO-RBHR-CKM, trained on the whole swarm", "s-"),
        ("trained_final", f"MAPPO-RBHR-CKM, trained at k = {trained_level}", "^--"),
    )
    return _see_against(
        rows,
        series,
        lambda r: r["level"],
        path,
        "UAVs that join late, and as many that land early, per mission",
        "A changing swarm\n(final models; mean, 95 % CI over seeds)",
        xticks=sorted(r["level"] for r in rows),
    )
