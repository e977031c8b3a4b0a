"""``python -m sagin.experiments NAME``: run one of the paper's experiments and aggregate it.

    python -m sagin.experiments compare --profile quick --seeds 3          # Fig. fig4
    python -m sagin.experiments ablation --profile quick --workers 2       # Fig. fig6
    python -m sagin.experiments complexity --profile paper                 # Table online_complexity
    python -m sagin.experiments sweep-channel --profile swarm20 --only 'ao-*'  # channel study, AO
    python -m sagin.experiments compare --profile paper --estimate 20      # cost from 20 missions
    python -m sagin.experiments compare --backend ray --address auto       # on a Ray cluster
    python -m sagin.experiments compare --dry-run                          # list runs and status
    python -m sagin.experiments list                                       # the experiments
    python -m sagin.experiments rebuild [--check]        # every table under results/ again

Run folders go to ``logs/experiments/<name>/<profile>/<label>__s<seed>/``; a finished run
(``done.json``) is skipped on re-run, so an interrupted experiment resumes where it stopped.
Results (CSV, markdown, PNG) go to ``.../<profile>/results/``.
"""

from __future__ import annotations

import os

for _k in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):  # before numpy
    os.environ.setdefault(_k, "1")

import argparse  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

from sagin import cli  # noqa: E402
from sagin.config.loading import split_profile  # noqa: E402
from sagin.env.missions import MISSION_BLOCKS  # noqa: E402
from sagin.experiments.registry import (  # noqa: E402
    EXPERIMENTS,
    PROFILES,
    Experiment,
    RunSpec,
    expected_cost,
    get_experiment,
    projected_wall_s,
)


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(
        prog="python -m sagin.experiments",
        description=__doc__.splitlines()[0],
        formatter_class=cli.HelpFormatter,
    )
    ap.add_argument(
        "name",
        choices=[*EXPERIMENTS, "list", "rebuild"],
        help="experiment, 'list', or 'rebuild' (every experiment folder under --root, default "
        "results/, aggregated again from its committed runs)",
    )
    ap.add_argument(
        "--seeds", type=int, default=None, help="seeds 0..N-1 (default: train.num_seeds)"
    )
    ap.add_argument("--backend", default="local", choices=["local", "ray"])
    ap.add_argument("--address", default=None, help="Ray cluster address (default: start one)")
    ap.add_argument(
        "--workers",
        type=int,
        default=None,
        help="concurrent runs, one core each (default: 2 on >= 2 cores; 1 for 'complexity')",
    )
    ap.add_argument("--root", default=None, help="experiment folder (default: logs/experiments/"
                    "<name>/<profile>)")  # fmt: skip
    ap.add_argument("--only", default="", help="comma-separated arm labels to run")
    ap.add_argument(
        "--missions",
        choices=list(MISSION_BLOCKS),
        default=None,
        help="the final evaluations' missions: dev (the development missions, default) or test "
        "(the sealed test block: for a claim's final tables only; use its own --root)",
    )
    cli.add_config_arguments(
        ap,
        default_profile="quick",
        profile_help="experiment profile",
        config=False,
        set_help="override for every run (changes the runs: use another --root)",
    )
    ap.add_argument(
        "--no-reuse",
        action="store_true",
        help="train every run here, even one whose identical finished run (same variant, seed, "
        "profile, evaluation and resolved configuration) is in another folder under "
        "logs/experiments (by default it is copied)",
    )
    ap.add_argument("--dry-run", action="store_true", help="list the runs and their status")
    ap.add_argument("--aggregate-only", action="store_true", help="only rebuild the results")
    ap.add_argument(
        "--estimate",
        type=int,
        default=None,
        metavar="E1",
        help="project the cost from one E1-mission run per arm (into <root>-estimate-E1)",
    )
    ap.add_argument(
        "--export",
        default=None,
        metavar="DIR",
        help="copy the finished runs' small artifacts to DIR/<name>/<root's name, by default the "
        "profile>/ and aggregate every run that folder holds (results as data; runs nothing)",
    )
    ap.add_argument(
        "--check",
        action="store_true",
        help="with rebuild: rebuild in a temporary copy and exit 1 if a table differs from "
        "the committed one",
    )
    ap.add_argument("--no-progress", action="store_true")
    args = ap.parse_args(argv)
    args.given = cli.given_config_flags(args)  # before the defaults fill them in
    args.profile, args.overrides = cli.profile_of(args, "quick"), cli.overrides_of(args)
    # A derived profile runs as its embedded one with its overrides first among the --set ones:
    # its runs are the same runs (reused, rebuilt) as `--profile swarm20 --set ...`; only the
    # default folder keeps its name.
    args.root_name = args.profile
    args.profile, derived = split_profile(args.profile)
    args.overrides = [*derived, *args.overrides]
    return args


def main(argv: list[str] | None = None) -> int:
    # extensions named by SAGIN_PLUGINS / entry points (--only)
    if (refused := cli.load_plugins()) is not None:
        return refused
    args = parse_args(argv)
    if args.name == "list":
        return _list()
    if args.name == "rebuild":
        return _rebuild(args)
    if args.check:
        print("error: --check: only with rebuild", file=sys.stderr)
        return 2
    from sagin.config import ConfigError
    from sagin.experiments.backends import BackendError, make_backend
    from sagin.experiments.driver import MixedRunError, default_root, run_experiment

    experiment = get_experiment(args.name)
    root = Path(args.root) if args.root else default_root(args.name, args.root_name)
    workers = args.workers
    if workers is None:
        workers = 1 if experiment.serial else min(2, os.cpu_count() or 1)
    elif experiment.serial and workers > 1:
        print(f"note: {args.name} measures inference times; {workers} concurrent runs share "
              "the cores", file=sys.stderr)  # fmt: skip
    only = tuple(x for x in args.only.split(",") if x)
    if args.seeds is not None and args.seeds < 1:
        print(f"error: --seeds: must be >= 1, got {args.seeds}", file=sys.stderr)
        return 2
    try:
        specs = experiment.runs(
            args.profile, args.seeds, only, tuple(args.overrides), missions=args.missions or "dev"
        )
        if args.estimate is not None:
            from sagin.experiments.estimate import run_estimate

            est_root = root.with_name(f"{root.name}-estimate-{args.estimate}")
            seeds = len({s.seed for s in specs})
            run_estimate(
                experiment, args.profile, seeds, workers, est_root,
                make_backend(args.backend, workers, args.address), args.estimate,
                progress=not args.no_progress,
            )  # fmt: skip
            return 0
        if args.dry_run:
            _dry_run(specs, root, args.profile, workers)
            return 0
        if args.export or args.aggregate_only:
            _aggregate_only(args, experiment, specs, root)
            return 0
        report = run_experiment(
            experiment,
            specs,
            root,
            make_backend(args.backend, workers, args.address),
            args.profile,
            progress=not args.no_progress,
            # A finished run of the same resolved configuration there is copied, whatever its
            # experiment, folder, label or the spelling of its overrides (driver._same_run).
            experiments_dir=None if args.no_reuse else Path("logs/experiments"),
        )
    except (ValueError, ConfigError, BackendError, MixedRunError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:  # Ctrl-C, or SIGTERM (a scheduler's stop) with the local backend
        print(
            f"interrupted: the finished runs in {root} are kept; the same command continues the "
            "others (a learned run from its last checkpoint)",
            file=sys.stderr,
        )
        return 130
    print(f"{len(report.results)} runs in {report.wall_s:.0f} s; results in {root / 'results'}/")
    for path in report.outputs:
        print(f"  {path}")
    for res in report.failed:
        print(f"FAILED {res.run_name}: {res.error}", file=sys.stderr)
    return 1 if report.failed else 0


def _list() -> int:
    """``list``: the experiments and their arms."""
    for e in EXPERIMENTS.values():
        labels = ", ".join(a.label for a in e.all_arms("quick"))
        print(f"{e.name:<13} {e.paper_ref:<24} {e.title}\n{'':<13} arms: {labels}")
    return 0


def _aggregate_only(
    args: argparse.Namespace, experiment: Experiment, specs: list[RunSpec], root: Path
) -> None:
    """``--export DIR`` (copy the finished runs' small artifacts there, then aggregate them
    there) or ``--aggregate-only`` (aggregate in place); runs nothing."""
    from sagin.experiments.aggregate import aggregate

    if args.export:
        from sagin.experiments.rebuild import RebuildError, infer_invocation
        from sagin.experiments.records import export_runs

        dest = Path(args.export) / args.name / root.name  # root.name: the profile by default
        runs = export_runs(root, dest, specs)
        print(f"{len(runs)} finished runs exported to {dest}/")
        root = dest
        try:
            # The folder's tables cover every run it holds, the ones exported before too
            # (as `rebuild` makes them), not only this call's --only.
            specs = infer_invocation(dest).specs()
        except RebuildError as exc:
            print(f"note: {exc}; the tables cover this call's runs only")
    for path in aggregate(experiment, root, specs, args.profile):
        print(path)


def _dry_run(specs: list[RunSpec], root: Path, profile: str, workers: int) -> None:
    """``--dry-run``: each run's status and expected cost, and the projected wall time."""
    from sagin.experiments.configs import config_drift
    from sagin.experiments.driver import available
    from sagin.experiments.runner import is_finished

    print(f"folder {root}")
    todo = 0.0
    for s in specs:
        why = available(s)
        status = why or ("finished" if is_finished(root / s.run_name) else "to run")
        if status == "finished" and config_drift(s, root / s.run_name):
            status = "stale"  # another configuration: the run refuses it
        cost = expected_cost(s)
        todo += cost if status == "to run" else 0.0
        print(f"{s.run_name:<40} {s.kind:<8} {status:<10} cost {cost:5.2f}")
    print(
        f"to run: about {todo:.1f} MAPPO runs of wall time on {profile} (one "
        "core each); --estimate E1 measures it from one E1-mission run per arm"
    )
    costs = [
        expected_cost(s)
        for s in specs
        if available(s) is None and not is_finished(root / s.run_name)
    ]
    unit = PROFILES[profile].mappo_run_s
    walls = [
        f"{n} cores {projected_wall_s(costs, n, unit) / 3600:.1f} h"
        for n in sorted({workers, 2, 16, 64})
    ]
    print(
        f"projected wall time (one MAPPO run = {unit:.0f} s on {profile}, longest "
        f"runs first): {', '.join(walls)}"
    )


def _rebuild(args: argparse.Namespace) -> int:
    """``rebuild``: every experiment folder under ``--root`` (default ``results``) again."""
    from sagin.experiments.rebuild import (
        experiment_folders,
        infer_invocation,
        rebuild_folder,
        skipped_folders,
    )

    # Each folder's runs say how it was aggregated: a flag that would change it is refused.
    ignored = [
        *args.given,
        *(
            flag
            for flag, value in (
                ("--seeds", args.seeds),
                ("--only", args.only),
                ("--missions", args.missions),
                ("--workers", args.workers),
                ("--address", args.address),
                ("--estimate", args.estimate),
                ("--export", args.export),
                ("--aggregate-only", args.aggregate_only),
                ("--backend", args.backend != "local"),
            )
            if value not in (None, "", False)
        ),
    ]
    if ignored:
        print(
            f"error: {ignored[0]}: not with rebuild (each folder's runs name their experiment, "
            "profile, arms, seeds and --set)",
            file=sys.stderr,
        )
        return 2
    results = Path(args.root or "results")
    if not results.is_dir():
        print(f"error: --root: no folder {str(results)!r}", file=sys.stderr)
        return 2
    folders = experiment_folders(results)
    differ = 0
    try:
        for i, folder in enumerate(folders, 1):
            if args.dry_run:
                print(infer_invocation(folder).command())
                continue
            outcome = rebuild_folder(folder, check=args.check)
            what = (
                f"differs: {', '.join(outcome.differs)}"
                if outcome.differs
                else ("same as committed" if args.check else f"{len(outcome.written)} files")
            )
            differ += bool(outcome.differs)
            print(f"[{i}/{len(folders)}] {folder}: {what}", flush=True)
            if outcome.differs:
                print(f"    {outcome.invocation.command()}")
    except ValueError as exc:  # RebuildError, or a done.json that is not one
        print(f"error: {exc}", file=sys.stderr)
        return 2
    skipped = skipped_folders(results)
    if skipped and not args.dry_run:
        print(
            f"not experiment folders (no run specs; made by the commands RESULTS.md names): "
            f"{', '.join(str(p) for p in skipped)}"
        )
    if args.check and not args.dry_run:
        print(f"{len(folders) - differ} of {len(folders)} folders rebuild to the committed tables")
    return 1 if differ else 0


if __name__ == "__main__":
    raise SystemExit(main())
