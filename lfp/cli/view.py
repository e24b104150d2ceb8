"""``lfp view``: open a Rerun recording in the viewer, or summarise it where there is no display."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

__all__ = ["add_parser", "run"]


def add_parser(sub) -> None:
    v = sub.add_parser("view", help="open a Rerun recording in the viewer (or summarise it where there is none)")
    v.add_argument("recording", type=Path, metavar="FILE.rrd")
    v.add_argument("--summary", action="store_true", help="print the entities and rows instead of opening a viewer")
    v.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import os
    import shutil
    import subprocess

    from core.recording import summarise_recording

    if not args.recording.is_file():
        raise ValueError(f"no recording at {args.recording}")
    has_display = bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")) or sys.platform == "darwin"
    viewer = shutil.which("rerun") or str(Path(sys.executable).with_name("rerun"))
    if not args.summary and has_display and Path(viewer).exists():
        return subprocess.run([viewer, str(args.recording)], check=False).returncode
    summary = summarise_recording(args.recording)
    for entity, entry in summary.items():
        kind = "static" if entry["static"] else ", ".join(entry["timelines"])
        print(f"{entity:60s} {entry['rows']:8d} rows  {kind}")
    if not args.summary:
        print(f"lfp view: no display here; copy {args.recording} to a machine with one and run "
              f"`rerun {args.recording.name}` (pip install rerun-sdk==0.41.0)", file=sys.stderr)
    return 0
