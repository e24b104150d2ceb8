"""``lfp export`` and ``lfp import``: the episodes in a dataset format other tools read, and back.

One format so far: ``lerobot``, Hugging Face LeRobot's LeRobotDataset v3.0 (``lfp_baxter.lfp.datasets.lerobot``,
docs/data_format.md).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from lfp_baxter.lfp.app.cli.common import check_folder

__all__ = ["add_export_parser", "add_import_parser", "add_parsers", "run_export", "run_import"]

FORMATS = ("lerobot",)

EXPORT_EXAMPLES = """examples:
  lfp export --format lerobot --data data --out data-lerobot
  lfp export --format lerobot --data data --out movetopos-lerobot --task movetopos --task primitive
  rerun data-lerobot          (Rerun's viewer opens the folder)"""

IMPORT_EXAMPLES = """examples:
  lfp import --format lerobot --data data-lerobot --out data-again"""


def add_parsers(sub) -> None:
    """``export`` and ``import``."""
    add_export_parser(sub)
    add_import_parser(sub)


def add_export_parser(sub) -> None:
    e = sub.add_parser("export", help="write the episodes as a LeRobotDataset v3.0 (parquet, lossless PNG frames)",
                       epilog=EXPORT_EXAMPLES, formatter_class=argparse.RawDescriptionHelpFormatter)
    e.add_argument("--format", choices=FORMATS, required=True, help="the dataset format to write")
    e.add_argument("--data", type=Path, required=True, metavar="EPISODES", help="the episodes' folder (lfp collect --out)")
    e.add_argument("--out", type=Path, required=True, metavar="DATASET", help="the dataset folder to write")
    e.add_argument("--task", action="append", metavar="TASK",
                   help="only the episodes of this task (as their manifest names it: movetopos, pushpull, a task "
                        "file's name, or primitive for the robot's primitive runs); given several times, each; "
                        "default: every episode")
    e.add_argument("--fps", type=int, default=None,
                   help="the dataset's nominal frames per second (timestamp = frame_index / fps; the real capture "
                        "times are in observation.capture_time); default 1, one frame per grid step")
    e.add_argument("--overwrite", action="store_true", help="replace DATASET if it exists")
    e.set_defaults(func=run_export)


def add_import_parser(sub) -> None:
    i = sub.add_parser("import", help="read a LeRobotDataset v3.0 written by lfp export back into episodes",
                       epilog=IMPORT_EXAMPLES, formatter_class=argparse.RawDescriptionHelpFormatter)
    i.add_argument("--format", choices=FORMATS, required=True, help="the dataset format to read")
    i.add_argument("--data", type=Path, required=True, metavar="DATASET", help="the dataset folder")
    i.add_argument("--out", type=Path, required=True, metavar="EPISODES", help="the episodes' folder to write")
    i.add_argument("--overwrite", action="store_true", help="replace EPISODES if it exists")
    i.set_defaults(func=run_import)


def run_export(args: argparse.Namespace) -> int:
    from lfp_baxter.lfp.datasets.lerobot import DEFAULT_FPS, export_lerobot, print_progress

    check_folder(args.out, "--out")
    summary = export_lerobot(args.data, args.out, tasks=args.task,
                             fps=DEFAULT_FPS if args.fps is None else args.fps,
                             overwrite=args.overwrite, progress=print_progress)
    print(f"lfp export: {summary.episodes} episodes, {summary.frames} frames, {len(summary.tasks)} tasks "
          f"in {summary.data_files} data file(s) -> {summary.path}")
    return 0


def run_import(args: argparse.Namespace) -> int:
    from lfp_baxter.lfp.datasets.lerobot import import_lerobot, print_progress

    check_folder(args.out, "--out")
    names = import_lerobot(args.data, args.out, overwrite=args.overwrite, progress=print_progress)
    print(f"lfp import: {len(names)} episodes -> {args.out}")
    return 0
