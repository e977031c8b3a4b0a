"""Finished run folders -> aggregated CSV, markdown tables and PNG figures.

Statistics across seeds: each run contributes one number per metric (its mean SEE over its
evaluation missions; its curve value at an episode), and arms are summarized by the mean and
the half-width of the Student-t 95 % confidence interval over seeds (0 with one seed). Curves
are aligned by training episode; at an episode where some seeds have no value the band uses
the seeds that do.

Outputs in ``<experiment>/results/``:

=======================  ===================================================================
``runs.csv``             one row per finished run
``summary.csv``, ``.md`` one row per arm: seeds, SEE mean and 95 % CI over seeds, relative to
                         the reference arm, what the paper reports
``curves.csv``           per arm, metric and episode: mean, CI half-width, seeds
``robust.csv``, ``.md``  per arm: IQM and mean with hierarchical bootstrap CIs over seeds x
                         missions, probability of improvement of the first arm over it
``marl_eval.json``       the runs in marl-eval's raw-data layout
``<name>_curves.png``    SEE during training (evaluation on the true channel; training
                         missions, moving average), mean and 95 % CI bands; AO as levels
``<name>_final.png``     final SEE per arm with 95 % CI error bars
``training.png``         Fig. fig3: episode return, SEE, critic loss (``training`` only)
``complexity.*``         Table online_complexity (``complexity`` only, see ``tables.py``)
``overhead.*``           Table csi_overhead2 (``overhead`` only)
``static_gain.*``,       the channel study: static MA gain per point, with-MA over without-MA
``channel.*``            per point, figure (``sweep-channel`` only, :mod:`.channel`)
``size.*``               SEE against the swarm size, the U0 model flown at every U
                         (``sweep-size`` only, :mod:`.size`)
``map_age.*``            SEE against the share of scatterers moved since the map was measured
                         (``sweep-map-age`` only, :mod:`.map_age`)
``churn.*``              SEE against the changing-swarm level, UAVs that join late and land
                         early (``sweep-churn`` only, :mod:`.churn`)
``load.*``               each arm's SEE and the reward and critic claims' ratios at every BS
                         capacity (``sweep-load`` only, :mod:`.load`)
=======================  ===================================================================
"""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sagin.env.missions import MISSION_BLOCKS
from sagin.experiments import channel, churn, load, map_age, size, stability, tables
from sagin.experiments.methods import METHODS, trains
from sagin.experiments.records import RunRecord, load_runs, mixed_configurations, write_csv
from sagin.experiments.registry import Experiment, RunSpec
from sagin.names import display_name, figure_name
from sagin.plots import experiments as plots
from sagin.stats import (
    Band,
    band,
    hierarchical_bootstrap_ci,
    iqm_ratio,
    mean_ci95,
    moving_average,
    probability_of_improvement,
)

__all__ = [
    "aggregate",
    "curves",
    "final_models",
    "marl_eval_json",
    "missions_text",
    "robust_rows",
    "score_matrices",
    "seed_ratios",
    "summarize",
    "write_robust",
]


# ---------------------------------------------------------------------------- writing


def _fmt(x: float, digits: int = 1) -> str:
    return "n/a" if not math.isfinite(x) else f"{x:,.{digits}f}"


def _arm_order(specs: Sequence[RunSpec]) -> list[str]:
    return list(dict.fromkeys(s.label for s in specs))


def summarize(
    experiment: Experiment, specs: Sequence[RunSpec], records: Sequence[RunRecord]
) -> list[dict[str, Any]]:
    """One row per arm: seeds finished, SEE mean and CI over seeds, gain vs the reference."""
    by_label: dict[str, list[RunRecord]] = {}
    for r in records:
        by_label.setdefault(r.spec.label, []).append(r)
    planned = {lab: sum(s.label == lab for s in specs) for lab in _arm_order(specs)}
    rows: list[dict[str, Any]] = []
    for label in _arm_order(specs):
        recs = by_label.get(label, [])
        per_seed = [float(r.see_bpj.mean()) for r in recs if r.see_bpj is not None]
        mean, half = mean_ci95(per_seed) if per_seed else (math.nan, math.nan)
        kind = next(s.kind for s in specs if s.label == label)
        rows.append(
            {
                "label": label,
                "kind": kind,
                "seeds": len(recs),
                "planned": planned[label],
                "see_mean_bpj": mean,
                "see_ci95_bpj": half,
                "wall_s_per_run": float(np.mean([r.done["wall_s"] for r in recs]))
                if recs
                else math.nan,
                "paper": experiment.paper_notes.get(label, ""),
            }
        )
    ref = next((r for r in rows if r["label"] == experiment.reference), None)
    for row in rows:
        if ref is not None and math.isfinite(ref["see_mean_bpj"]) and row["see_mean_bpj"] > 0:
            row["vs_ref_pct"] = 100 * (row["see_mean_bpj"] / ref["see_mean_bpj"] - 1)
            row["ref_over_pct"] = 100 * (ref["see_mean_bpj"] / row["see_mean_bpj"] - 1)
        else:
            row["vs_ref_pct"] = row["ref_over_pct"] = math.nan
    if any(r.see_final_bpj is not None for r in records):
        for row in rows:
            final = [
                float(r.see_final_bpj.mean())
                for r in by_label.get(row["label"], [])
                if r.see_final_bpj is not None
            ]
            row["see_final_mean_bpj"], row["see_final_ci95_bpj"] = (
                mean_ci95(final) if final else (math.nan, math.nan)
            )
    return rows


def final_models(records: Sequence[RunRecord]) -> list[RunRecord] | None:
    """``records`` with each learned run's final model's evaluation in place of its selected
    model's (the others unchanged); None when no run evaluated its final model."""
    if not any(r.see_final_bpj is not None for r in records):
        return None
    return [r._replace(see_bpj=r.see_final_bpj) if trains(r.spec.kind) else r
            for r in records]  # fmt: skip


def missions_text(specs: Sequence[RunSpec]) -> str:
    """The evaluation missions of ``specs`` in words: their block(s) and seed range(s)."""
    parts = []
    for block in dict.fromkeys(s.missions for s in specs if s.kind != "probe"):
        first = MISSION_BLOCKS[block]
        count = max(s.eval_episodes for s in specs if s.missions == block)
        name = "the sealed test block" if block == "test" else "development"
        parts.append(f"{name}, seeds {first}-{first + count - 1}")
    return "; ".join(parts) or "none"


def _summary_md(
    experiment: Experiment,
    profile: str,
    rows: list[dict[str, Any]],
    missions: str,
    mixed: dict[str, list[str]] | None = None,
) -> str:
    ref = experiment.reference
    ref_name = display_name(ref) if ref else "-"
    final = any("see_final_mean_bpj" in r for r in rows)
    lines = [
        f"# {experiment.name}: {experiment.title} ({figure_name(experiment.paper_ref)}), "
        f"profile {profile}",
        "",
        "SEE on the true channel of each learned run's selected model (`best_model.zip`, the "
        "best on the validation missions; AO: its per-slot optimization), mean over the run's "
        "evaluation missions; then mean and Student-t 95 % CI over seeds."
        + (
            " The final-model columns: each run's `final_model.zip` on the same missions."
            if final
            else ""
        ),
        "",
        f"Evaluation missions: {missions}.",
        "",
        f"| method | arm | kind | seeds | SEE mean [bit/J] | 95 % CI | vs {ref_name} | "
        f"{ref_name} over it | "
        + ("final model SEE [bit/J] | 95 % CI | " if final else "")
        + "wall per run [s] | paper |",
        "|---|---|---|---|---|---|---|---|" + ("---|---|" if final else "") + "---|---|",
    ]
    for r in rows:
        seeds = f"{r['seeds']}" + (f" of {r['planned']}" if r["seeds"] < r["planned"] else "")
        fin = (
            f"{_fmt(r['see_final_mean_bpj'])} | ± {_fmt(r['see_final_ci95_bpj'])} | "
            if final
            else ""
        )
        lines.append(
            f"| {display_name(r['label'])} | `{r['label']}` | {r['kind']} | {seeds} | "
            f"{_fmt(r['see_mean_bpj'])} | "
            f"± {_fmt(r['see_ci95_bpj'])} | {_fmt(r['vs_ref_pct'])} % | "
            f"{_fmt(r['ref_over_pct'])} % | {fin}{_fmt(r['wall_s_per_run'], 0)} | {r['paper']} |"
        )
    missing = [r["label"] for r in rows if r["seeds"] == 0]
    if missing:
        lines += ["", f"Not run (or not finished): {', '.join(missing)}."]
    for label, keys in (mixed or {}).items():
        lines += ["", f"**{label}: its seeds ran under different configurations** "
                  f"({'; '.join(keys[:3])}); its mean mixes them."]  # fmt: skip
    return "\n".join(lines) + "\n"


def score_matrices(
    specs: Sequence[RunSpec], records: Sequence[RunRecord]
) -> dict[str, NDArray[np.float64]]:
    """``label -> (S, K)`` per-mission SEE [bit/J] of each arm's finished runs (seeds in rows,
    evaluation missions in columns; arms whose runs flew different numbers of missions keep
    the first ``K`` they share)."""
    out = {}
    for label in _arm_order(specs):
        runs = [r.see_bpj for r in records if r.spec.label == label and r.see_bpj is not None]
        if runs:
            k = min(len(x) for x in runs)
            out[label] = np.stack([np.asarray(x[:k], np.float64) for x in runs])
    return out


def robust_rows(specs: Sequence[RunSpec], records: Sequence[RunRecord]) -> list[dict[str, Any]]:
    """Per arm: IQM and mean with hierarchical bootstrap 95 % CIs over seeds x missions, and the
    probability that the experiment's first arm (the proposed method) beats it on a mission."""
    scores = score_matrices(specs, records)
    if not scores:
        return []
    first = next(iter(scores))
    rows = []
    for label, m in scores.items():
        q = hierarchical_bootstrap_ci(m, "iqm")
        a = hierarchical_bootstrap_ci(m, "mean")
        same = label != first and scores[first].shape[1] == m.shape[1]
        poi = probability_of_improvement(scores[first], m) if same else None
        ratio = iqm_ratio(scores[first], m) if same else None
        rows.append(
            {
                "label": label,
                "seeds": m.shape[0],
                "missions": m.shape[1],
                "iqm_bpj": q.estimate,
                "iqm_low_bpj": q.low,
                "iqm_high_bpj": q.high,
                "mean_bpj": a.estimate,
                "mean_low_bpj": a.low,
                "mean_high_bpj": a.high,
                "poi_vs": first if poi is not None else "",
                "poi": poi.estimate if poi is not None else math.nan,
                "poi_low": poi.low if poi is not None else math.nan,
                "poi_high": poi.high if poi is not None else math.nan,
                "iqm_ratio": ratio.estimate if ratio is not None else math.nan,
                "iqm_ratio_low": ratio.low if ratio is not None else math.nan,
                "iqm_ratio_high": ratio.high if ratio is not None else math.nan,
            }
        )
    return rows


def marl_eval_json(
    experiment: Experiment, specs: Sequence[RunSpec], records: Sequence[RunRecord], profile: str
) -> dict[str, Any]:
    """The runs in marl-eval's raw-data layout (environment -> task -> algorithm -> run ->
    steps and ``absolute_metrics``): each evaluation during training is a step (its mean SEE
    over the model-selection missions, one value), the final evaluation's per-mission SEE the
    absolute metric."""
    algorithms: dict[str, Any] = {}
    for label in _arm_order(specs):
        for r in (r for r in records if r.spec.label == label and r.see_bpj is not None):
            assert r.see_bpj is not None
            run: dict[str, Any] = {}
            if r.training is not None:
                ep, ev = r.training["episode"], r.training["eval_see_bpj"]
                for i, k in enumerate(np.flatnonzero(np.isfinite(ev))):
                    run[f"step_{i}"] = {"step_count": int(ep[k]), "see_bpj": [float(ev[k])]}
            run["absolute_metrics"] = {"see_bpj": [float(x) for x in r.see_bpj]}
            algorithms.setdefault(label, {})[f"run_{r.spec.seed}"] = run
    return {"sagin": {f"{experiment.name}-{profile}": algorithms}}


def write_robust(
    experiment: Experiment,
    specs: Sequence[RunSpec],
    records: Sequence[RunRecord],
    profile: str,
    out: Path,
    name: str = "robust",
) -> list[Path]:
    """``<name>.csv`` / ``<name>.md`` (:func:`robust_rows`), and with the default name
    ``marl_eval.json``; ``robust-final`` for :func:`final_models`' records."""
    rows = robust_rows(specs, records)
    if not rows:
        return []
    keys = list(rows[0])
    written = [write_csv(out / f"{name}.csv", keys, [[r[k] for k in keys] for r in rows])]
    first = display_name(rows[0]["label"])
    which = (
        " Learned arms: each run's final model (`final_model.zip`)."
        if name == "robust-final"
        else ""
    )
    lines = [
        f"# {experiment.name}, profile {profile}: robust statistics",
        "",
        f"Evaluation missions: {missions_text(specs)}.{which}",
        "",
        "Over seeds x evaluation missions: interquartile mean (IQM) and mean with hierarchical "
        "bootstrap 95 % CIs (seeds resampled as whole runs, then missions; 2000 resamples), and "
        "the "
        f"probability that a run of {first} scores above a run of the arm on a mission "
        "(Mann-Whitney, averaged over missions; 0.5 = no difference), and the ratio of its IQM "
        "to the arm's with the same bootstrap. Agarwal et al., NeurIPS 2021; `sagin.stats`.",
        "",
        f"| method | arm | seeds x missions | IQM [bit/J] | 95 % CI | mean [bit/J] | 95 % CI | "
        f"P({first} > arm) | 95 % CI | IQM of {first} / arm's | 95 % CI |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        poi = (
            f"{r['poi']:.2f} | [{r['poi_low']:.2f}, {r['poi_high']:.2f}]"
            if math.isfinite(r["poi"])
            else "— | —"
        )
        poi += (
            f" | {r['iqm_ratio']:.3f} | [{r['iqm_ratio_low']:.3f}, {r['iqm_ratio_high']:.3f}]"
            if math.isfinite(r["iqm_ratio"])
            else " | — | —"
        )
        lines.append(
            f"| {display_name(r['label'])} | `{r['label']}` | {r['seeds']} x {r['missions']} | "
            f"{_fmt(r['iqm_bpj'])} | "
            f"[{_fmt(r['iqm_low_bpj'])}, {_fmt(r['iqm_high_bpj'])}] | {_fmt(r['mean_bpj'])} | "
            f"[{_fmt(r['mean_low_bpj'])}, {_fmt(r['mean_high_bpj'])}] | {poi} |"
        )
    lines += _seed_ratio_lines(experiment, specs, records)
    md = out / f"{name}.md"
    md.write_text("\n".join(lines) + "\n")
    if name != "robust":
        return [*written, md]
    js = out / "marl_eval.json"
    js.write_text(json.dumps(marl_eval_json(experiment, specs, records, profile), indent=1))
    return [*written, md, js]


def seed_ratios(first: NDArray[np.float64], reference: NDArray[np.float64]) -> NDArray[np.float64]:
    """Each seed of ``first`` over the reference: the seed's mean SEE over the evaluation
    missions divided by the reference's mean over its seeds and the same missions.

    :param first: (S, K) per-mission SEE of the first arm's seeds.
    :param reference: (S', K) the reference arm's, on the same K missions.
    :raises ValueError: the two flew different numbers of missions.
    """
    if first.shape[1] != reference.shape[1]:
        raise ValueError(
            f"seed ratios need the same missions: {first.shape[1]} and {reference.shape[1]}"
        )
    return np.asarray(first.mean(axis=1) / reference.mean(), np.float64)


def _seed_ratio_lines(
    experiment: Experiment, specs: Sequence[RunSpec], records: Sequence[RunRecord]
) -> list[str]:
    """The per-seed ratios of the first arm over the experiment's reference, as Markdown."""
    scores = score_matrices(specs, records)
    ref = experiment.reference
    if not scores or ref is None or ref not in scores:
        return []
    first = next(iter(scores))
    if first == ref or scores[first].shape[1] != scores[ref].shape[1]:
        return []
    seeds = [r.spec.seed for r in records if r.spec.label == first and r.see_bpj is not None]
    ratios = seed_ratios(scores[first], scores[ref])
    cells = ", ".join(f"s{s}: {x:.3f}" for s, x in zip(seeds, ratios, strict=True))
    return [
        "",
        f"Per seed, {display_name(first)}'s mean over the missions / {display_name(ref)}'s "
        f"mean over its {scores[ref].shape[0]} seeds and the same missions: {cells} "
        f"(lowest {ratios.min():.3f}, {int((ratios >= 1.0).sum())} of {ratios.size} at 1.0 or "
        "above).",
    ]


CURVE_METRICS = ("eval_see_bpj", "train_see_bpj", "episode_return", "value_loss")


def curves(records: Sequence[RunRecord], smooth: bool = True) -> dict[tuple[str, str], Band]:
    """``(label, metric) -> Band`` over seeds of the learned runs' ``training.csv``.

    Per-mission metrics (all but ``eval_see_bpj``) are smoothed per seed by a trailing moving
    average over a twentieth of the missions before the band is taken.
    """
    out: dict[tuple[str, str], Band] = {}
    labels = list(dict.fromkeys(r.spec.label for r in records if r.training is not None))
    for label in labels:
        recs = [r for r in records if r.spec.label == label and r.training is not None]
        for metric in CURVE_METRICS:
            rows = []
            for r in recs:
                assert r.training is not None
                ep, y = r.training["episode"], r.training[metric]
                keep = np.isfinite(y)
                if not keep.any():
                    continue
                ep, y = ep[keep], y[keep]
                if smooth and metric != "eval_see_bpj":
                    y = moving_average(y, max(1, len(y) // 20))
                rows.append((ep, y))
            if rows:
                x = np.unique(np.concatenate([e for e, _ in rows]))
                out[(label, metric)] = band(x, rows)
    return out


def _level_kinds() -> tuple[str, ...]:
    """The run kinds drawn as levels beside the learning curves: the baselines'."""
    return tuple(kind for kind, method in METHODS.items() if method.baseline)


def _title(experiment: Experiment) -> str:
    return f"{figure_name(experiment.paper_ref)}: {experiment.title}"


def _runs_csv(records: Sequence[RunRecord], out: Path) -> Path:
    """``runs.csv``: one row per finished run."""
    keys = ["label", "variant", "kind", "seed", "see_mean_bpj", "see_ci95_bpj",
            "eval_missions", "wall_s", "run_dir"]  # fmt: skip
    rows = [
        [
            r.spec.label,
            r.spec.variant,
            r.spec.kind,
            r.spec.seed,
            r.done.get("see_mean_bpj", ""),
            r.done.get("see_ci95_bpj", ""),
            r.done.get("eval_missions", ""),
            r.done["wall_s"],
            r.run_dir.name,
        ]
        for r in records
    ]
    return write_csv(out / "runs.csv", keys, rows)


def _figures(
    experiment: Experiment,
    bands: dict[tuple[str, str], Band],
    rows: list[dict[str, Any]],
    budget: list[dict[str, Any]],
    out: Path,
) -> list[Path]:
    """The experiment's PNG figures: its own (training panels, budget, sweep), then the SEE
    curves and the final-SEE bars."""
    written = []
    if experiment.output == "training":
        written.append(plots.training_figure(bands, out / "training.png", _title(experiment)))
    if experiment.output == "budget" and any(r["seeds"] for r in budget):
        written.append(plots.budget_figure(budget, out / "budget.png", _title(experiment)))
    if experiment.output == "sweep" and any(r["seeds"] for r in rows):
        written.append(
            plots.sweep_figure(rows, out / f"{experiment.name}_sweep.png", _title(experiment))
        )
    written.append(
        plots.curves_figure(
            bands, rows, out / f"{experiment.name}_curves.png", _title(experiment), _level_kinds()
        )
    )
    written.append(
        plots.final_figure(
            rows,
            out / f"{experiment.name}_final.png",
            figure_name(experiment.paper_ref),
            _level_kinds(),
        )
    )
    return written


def aggregate(
    experiment: Experiment,
    root: Path,
    specs: Sequence[RunSpec],
    profile: str,
    figures: bool = True,
) -> list[Path]:
    """Write the experiment's results from its finished runs; returns the files written.

    :param figures: draw the PNG/PDF figures too (``rebuild --check`` compares the tables
        only, and drawing is most of the time).
    """
    records = load_runs(root, specs)
    mixed = mixed_configurations(records)
    for label, keys in mixed.items():
        print(
            f"warning: {root}: the seeds of {label!r} ran under different configurations "
            f"({'; '.join(keys[:3])}): its mean mixes them",
            file=sys.stderr,
        )
    out = root / "results"
    out.mkdir(parents=True, exist_ok=True)
    written = [_runs_csv(records, out)]
    if experiment.output in ("complexity", "overhead"):
        written += tables.write_table(experiment, records, specs, profile, out)
        return written
    rows = summarize(experiment, specs, records)
    final = final_models(records)
    keys = [
        "label",
        "kind",
        "seeds",
        "planned",
        "see_mean_bpj",
        "see_ci95_bpj",
        "vs_ref_pct",
        "ref_over_pct",
        *(("see_final_mean_bpj", "see_final_ci95_bpj") if final is not None else ()),
        "wall_s_per_run",
        "paper",
    ]
    written.append(write_csv(out / "summary.csv", keys, [[r[k] for k in keys] for r in rows]))
    md = out / "summary.md"
    md.write_text(_summary_md(experiment, profile, rows, missions_text(specs), mixed))
    written.append(md)
    written += write_robust(experiment, specs, records, profile, out)
    if final is not None:
        written += write_robust(experiment, specs, final, profile, out, "robust-final")
    written += stability.write_stability(stability.stability_rows(records), out)
    budget: list[dict[str, Any]] = []
    if experiment.output == "budget":
        files, budget = tables.write_budget(experiment, rows, records, profile, out)
        written += files
    if experiment.output == "channel":
        written += channel.write_channel(specs, records, profile, out, figures)
    if experiment.output == "size":
        written += size.write_size(records, profile, out, figures)
    if experiment.output == "map_age":
        written += map_age.write_map_age(records, profile, out, figures)
    if experiment.output == "churn":
        written += churn.write_churn(records, profile, out, figures)
    if experiment.output == "load":
        written += load.write_load(records, profile, out)
    bands = curves(records)
    written.append(
        write_csv(
            out / "curves.csv",
            ["label", "metric", "episode", "mean", "ci95", "seeds"],
            [
                [label, metric, int(x), m, h, int(n)]
                for (label, metric), b in bands.items()
                for x, m, h, n in zip(b.x, b.mean, b.half, b.n, strict=True)
            ],
        )
    )
    if figures:
        written += _figures(experiment, bands, rows, budget, out)
    return written
