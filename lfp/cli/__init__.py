"""The ``lfp`` command line: ``collect``, ``train``, ``evaluate``, ``reproduce``, ``calibrate``,
``robustness``, ``bridge``, ``bridge-check``, ``baxter-sim`` and ``view``, one module per group of commands.

Each command imports what it needs when it runs (the backends through :mod:`lfp.backends`):
importing this package loads neither torch nor a simulator.
"""

from __future__ import annotations

import argparse
import sys

from lfp.cli import collect, dataset, evaluate, reproduce, robot, train, view
from lfp.cli.collect import randomised_rooms

__all__ = ["build_parser", "main", "randomised_rooms"]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="lfp", description="Learning from Prediction on a Baxter")
    sub = parser.add_subparsers(dest="command", required=True)
    collect.add_parser(sub)
    train.add_parser(sub)
    evaluate.add_evaluate_parser(sub)
    reproduce.add_parser(sub)
    robot.add_calibrate_parser(sub)
    evaluate.add_robustness_parser(sub)
    robot.add_bridge_parser(sub)
    robot.add_bridge_check_parser(sub)
    robot.add_baxter_sim_parser(sub)
    view.add_parser(sub)
    dataset.add_parsers(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (ValueError, KeyError) as error:  # RecordingError is a ValueError
        print(f"lfp {args.command}: error: {error}", file=sys.stderr)
        return 2
