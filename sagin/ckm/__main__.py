"""``python -m sagin.ckm {build,report}``: build and cache a channel knowledge map, or its
accuracy report (NMSE on held-out points at several measurement spacings)."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from sagin import cli
from sagin.ckm.map import ChannelKnowledgeMap, CKMError, cache_path, load_or_build
from sagin.ckm.report import format_rows, run_report
from sagin.config import ConfigError
from sagin.phy.scenario import build_scenario
from sagin.plots.ckm import plot_map_error

__all__ = ["main"]


def main(argv: list[str] | None = None) -> int:
    """``python -m sagin.ckm {build,report}``: build/cache a map, or the accuracy report."""
    if (refused := cli.load_plugins()) is not None:  # e.g. a plugin's channel model
        return refused
    ap = argparse.ArgumentParser(
        prog="python -m sagin.ckm", description=__doc__.splitlines()[0].replace("``", "")
    )
    sub = ap.add_subparsers(dest="command", required=True)
    for name in ("build", "report"):
        p = sub.add_parser(name, formatter_class=cli.HelpFormatter)
        cli.add_config_arguments(p)
        if name == "build":
            p.add_argument(
                "--force",
                action="store_true",
                help="rebuild and replace the cached map (e.g. a corrupt or foreign file)",
            )
        if name == "report":
            p.add_argument(
                "--spacings",
                type=float,
                nargs="+",
                default=[50.0, 25.0, 12.5],
                help="measurement grid spacings [m] to compare",
            )
            p.add_argument("--out", default="logs/ckm-report", help="output folder")
    args = ap.parse_args(argv)
    try:
        cfg = cli.config_from_args(args)
    except ConfigError as exc:
        return cli.refuse(exc)
    scenario = build_scenario(cfg.scenario)
    if args.command == "build":
        path = cache_path(scenario, cfg.ckm)
        try:
            ckm = load_or_build(scenario, cfg.ckm, force=args.force)
        except CKMError as exc:
            hint = "" if args.force else " (--force rebuilds and replaces the cached map)"
            print(f"error: {exc}{hint}", file=sys.stderr)
            return 2
        took = "cached" if math.isnan(ckm.build_seconds) else f"built in {ckm.build_seconds:.1f} s"
        print(f"{path} ({took})")
        return 0
    out = Path(args.out)

    def draw(spacing_m: float, ckm: ChannelKnowledgeMap) -> None:
        if spacing_m == cfg.ckm.spacing_m:  # the figures of the default map only
            plot_map_error(scenario, ckm, out / "ckm_gbs_gain_db.png")
            plot_map_error(scenario, ckm, out / "ckm_gbs_excess_m1.png", "excess_m[1]")

    try:
        rows = run_report(scenario, cfg.ckm, args.spacings, out, on_map=draw)
    except CKMError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(format_rows(rows))
    print(f"default spacing {cfg.ckm.spacing_m:g} m; tables and figures in {out}/")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
