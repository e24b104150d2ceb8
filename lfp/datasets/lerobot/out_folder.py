"""The folder an export or import writes: never over what it reads, built beside itself (what a
killed run left there removed first) and swapped into place whole; and the runs' progress lines.
"""

from __future__ import annotations

import shutil
import sys
from collections.abc import Callable
from pathlib import Path

from lfp_baxter.core.atomic_files import partial_folders

def check_out(out: Path, overwrite: bool, what: str, source: Path) -> None:
    # Replacing --out must never remove what is being read.
    out_full, source_full = out.resolve(), source.resolve()
    if out_full == source_full or out_full in source_full.parents or source_full in out_full.parents:
        raise ValueError(f"--out {out}: the same folder as --data {source}, or one holding the other; "
                         f"write the {what} elsewhere")
    for existing in (out, *out.parents):
        if existing.exists():
            if not existing.is_dir():
                raise ValueError(f"--out {out}: {existing} is a file, not a folder")
            break
    if out.exists() and any(out.iterdir()) and not overwrite:
        raise ValueError(f"--out {out}: exists and is not empty; give --overwrite to replace it "
                         f"with the {what}")


def discard_leftovers(out: Path, say: Callable[[str], None]) -> None:
    """Remove the partial folders of ``out`` that a killed run left beside it."""
    left = partial_folders(out.parent, out.name)
    for path in left:
        shutil.rmtree(path)
    if left:
        say(f"removed {len(left)} partial folder(s) of {out.name} that an interrupted run left")


def print_progress(line: str) -> None:
    print(line, file=sys.stderr, flush=True)
