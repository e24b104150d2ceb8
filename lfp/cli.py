"""The ``lfp`` command line: ``lfp collect`` (more subcommands arrive with the learning core)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def _cmd_collect(args: argparse.Namespace) -> int:
    from drivers.registry import open_driver
    from lfp.collect import collect
    from lfp.episodes import EpisodeStore
    from lfp.tasks import all_episodes, get_episode

    specs = [get_episode(name) for name in args.only] if args.only else list(all_episodes())
    if args.kind != "all":
        specs = [s for s in specs if s.kind == args.kind]
    store = EpisodeStore(args.out)
    with open_driver(args.driver) as driver:
        report = collect(driver, store, specs, progress=not args.no_progress)
    print(f"collect: {len(report.recorded)} episodes recorded, {len(report.skipped)} already complete, "
          f"{report.discarded_partials} partial episodes discarded, {report.seconds:.1f} s -> {args.out}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="lfp", description="Learning from Prediction on a Baxter")
    sub = parser.add_subparsers(dest="command", required=True)
    c = sub.add_parser("collect", help="record human demonstrations and robot primitive runs")
    c.add_argument("--out", type=Path, required=True, help="data folder (episodes are added or resumed)")
    c.add_argument("--driver", default="sim", help="robot backend: sim (default) or sim+kinematic")
    c.add_argument("--kind", choices=("all", "demonstration", "primitive"), default="all")
    c.add_argument("--only", nargs="+", metavar="EPISODE", help="record only these episodes (by name)")
    c.add_argument("--no-progress", action="store_true", help="no progress bar")
    c.set_defaults(func=_cmd_collect)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (ValueError, KeyError) as error:
        print(f"lfp {args.command}: error: {error}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
