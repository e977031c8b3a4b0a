"""``python -m sagin.plots PATH``: draw every figure of a run or an experiment folder.

    python -m sagin.plots results/compare/quick          # an experiment folder: its tables
                                                         # and figures, from the runs' files
    python -m sagin.plots logs/<run>                     # a train.py run: fly one test
                                                         # mission, draw scenario, trajectories
                                                         # and MA positions

An experiment folder is recognized by its runs' ``done.json``; its arms, seeds and overrides
are read from them (no ``--only``/``--seeds``/``--set`` needed), and ``results/`` is rebuilt
as ``python -m sagin.experiments NAME --aggregate-only`` does. A run folder holds
``config.yaml`` and ``run.json``; its best (else final) model flies test mission
``--seed`` on the true channel. Figures are PNG (300 dpi) and PDF.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from policies.factory import ModelFileError, load_variant_model
from sagin import cli
from sagin.env.missions import (
    ANOTHER_MODEL,
    DEV_SEED,
    RunFolderError,
    model_policy,
    resolve_run,
    run_missions,
)
from sagin.env.swarm import SwarmEnv
from sagin.experiments.aggregate import aggregate
from sagin.experiments.registry import RunSpec, get_experiment
from sagin.experiments.runner import read_spec
from sagin.plots import render
from sagin.variants import get_variant

__all__ = ["experiment_specs", "main"]


def experiment_specs(root: Path) -> list[RunSpec]:
    """The specs of the finished runs under ``root`` (from their ``done.json``), in the
    experiment's arm order then by seed.

    :raises ValueError: no finished run, or runs of different experiments.
    """
    specs = []
    for done in sorted(root.glob("*/done.json")):
        specs.append(read_spec(done.parent))  # ValueError naming a done.json that is not one
    if not specs:
        raise ValueError(f"{root}: no finished run (no */done.json)")
    names = {s.experiment for s in specs}
    if len(names) > 1:
        raise ValueError(f"{root}: runs of several experiments ({sorted(names)})")
    experiment = get_experiment(specs[0].experiment)
    order = [a.label for a in experiment.all_arms(specs[0].profile)]
    return sorted(specs, key=lambda s: (order.index(s.label) if s.label in order else 1e9, s.seed))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m sagin.plots",
        description=__doc__.splitlines()[0].replace("``", ""),
        formatter_class=cli.HelpFormatter,
    )
    ap.add_argument("path", help="an experiment folder or a train.py run folder")
    ap.add_argument("--seed", type=int, default=DEV_SEED, help="mission of a run's figures")
    ap.add_argument("--out", default=None, help="figures of a run (default: RUN/figures)")
    args = ap.parse_args(argv)
    if (refused := cli.load_plugins()) is not None:
        return refused
    root = Path(args.path)
    if not root.is_dir():
        return cli.refuse(f"{root} is not a folder", "error")
    if any(root.glob("*/done.json")):
        try:
            specs = experiment_specs(root)
        except ValueError as exc:
            return cli.refuse(exc, "error")
        written = aggregate(get_experiment(specs[0].experiment), root, specs, specs[0].profile)
        for path in written:
            print(path)
        return 0
    try:
        run = resolve_run(root)
    except RunFolderError as exc:
        return cli.refuse(exc, "error")
    if run.model_path is None:
        return cli.refuse(f"{root} holds no model", "error")
    variant = get_variant(run.variant)
    try:
        model = load_variant_model(run.variant, run.model_path, run.config, device="cpu")
    except ModelFileError as exc:
        return cli.refuse(f"{exc}; {ANOTHER_MODEL}", "error")
    env = SwarmEnv(run.config, variant.env_options(run.config, true_metrics=True))
    res = run_missions(env, model_policy(model), [args.seed])
    figures = render.render_episode(env, Path(args.out) if args.out else root / "figures")
    print(f"mission {args.seed}: SEE {res.see_bpj[0]:.1f} bit/J")
    for path in figures:
        print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
