"""Timing, and writing one benchmark's section of docs/benchmarks.md (leaving the others as they are)."""

from __future__ import annotations

import os
import platform
import re
import time
from pathlib import Path

import numpy as np

from lfp_baxter.core.atomic_files import write_text_atomic

BENCHMARKS_MD = Path(__file__).resolve().parents[1] / "docs" / "benchmarks.md"
_HEADER = "# Benchmarks\n\nEvery figure here was written by the script named in its section, on the machine it names.\n"


def machine() -> str:
    return f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}"


def time_call(fn, repeats: int = 20) -> float:
    """Median wall time (ms) of ``fn()``, after one warm-up call."""
    fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t0) * 1000)
    return float(np.median(times))


def publish(text: str, *paths: Path | None) -> None:
    """A benchmark's page: written whole (atomically) to each of ``paths`` given, and printed."""
    for path in paths:
        if path is not None:
            write_text_atomic(path, text)
    print(text)


def write_section(title: str, body: str, path: Path = BENCHMARKS_MD) -> None:
    text = path.read_text() if path.exists() else _HEADER
    section = f"## {title}\n\n{body.strip()}\n"
    pattern = re.compile(rf"^## {re.escape(title)}\n.*?(?=^## |\Z)", re.S | re.M)
    text = pattern.sub(lambda _: section + "\n", text) if pattern.search(text) else text.rstrip() + "\n\n" + section
    write_text_atomic(path, text.rstrip() + "\n")
