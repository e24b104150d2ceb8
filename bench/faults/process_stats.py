"""A process's threads, open file descriptors, child processes and resident memory, from /proc
(Linux): what the soak samples to show nothing leaks."""

from __future__ import annotations

import os
from dataclasses import asdict, dataclass
from pathlib import Path

__all__ = ["ProcessStats", "process_stats"]


@dataclass(frozen=True)
class ProcessStats:
    threads: int
    open_fds: int
    children: int
    rss_mb: float

    def to_dict(self) -> dict:
        return asdict(self)


def process_stats(pid: int) -> ProcessStats | None:
    """The process ``pid`` now; None if it is gone (or a zombie)."""
    proc = Path(f"/proc/{pid}")
    try:
        status = dict(line.split(":", 1) for line in (proc / "status").read_text().splitlines() if ":" in line)
        fds = len(os.listdir(proc / "fd"))
        children = sum(len((task / "children").read_text().split()) for task in (proc / "task").iterdir())
    except (FileNotFoundError, ProcessLookupError):
        return None
    if "VmRSS" not in status:  # a zombie (exited, not yet reaped): no memory, no life left
        return None
    return ProcessStats(threads=int(status["Threads"]), open_fds=fds, children=children,
                        rss_mb=int(status["VmRSS"].split()[0]) / 1024.0)
