"""A child process whose output lines are kept with the wall time each came, and copied to a log.

What the fault suite times faults and recoveries by: the stand-in says when a carry starts, the
bridge when a command succeeded; the time a line came is when it was said (give or take the
pipe's few milliseconds), so no log format needs a clock of its own.
"""

from __future__ import annotations

import os
import signal
import subprocess
import threading
import time
from collections.abc import Callable
from pathlib import Path

__all__ = ["LoggedProcess"]


class LoggedProcess:
    """``argv`` run with ``env`` from ``cwd``; ``ready``: a line that says it is up (a substring).
    ``stdin``: keep a pipe to its standard input (``tell``)."""

    def __init__(self, name: str, argv: list[str], log_path: Path, ready: str | None = None,
                 env: dict[str, str] | None = None, cwd: Path | None = None, stdin: bool = False) -> None:
        self.name, self.argv, self.log_path, self.ready = name, list(argv), Path(log_path), ready
        self.env, self.cwd, self.stdin = env, cwd, stdin
        self.log_path.parent.mkdir(parents=True, exist_ok=True)
        self.proc: subprocess.Popen | None = None
        self.lines: list[tuple[float, str]] = []  # (wall time, line) over every run
        self._changed = threading.Condition()
        self.starts = 0

    @property
    def pid(self) -> int | None:
        return self.proc.pid if self.proc is not None else None

    @property
    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def start(self, timeout_s: float = 120.0) -> LoggedProcess:
        """Start it; with ``ready``, return once it says so (RuntimeError if it exits or takes too long)."""
        started = time.time()
        self.proc = subprocess.Popen(self.argv, env=self.env, cwd=self.cwd, text=True, bufsize=1,
                                     stdin=subprocess.PIPE if self.stdin else subprocess.DEVNULL,
                                     stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
        self.starts += 1
        threading.Thread(target=self._read, args=(self.proc,), name=f"{self.name}-output", daemon=True).start()
        if self.ready is not None and self.wait_for(self.ready, started, timeout_s) is None:
            tail = "".join(line for _, line in self.lines[-30:])
            self.kill()
            raise RuntimeError(f"{self.name} did not say {self.ready!r} within {timeout_s:g} s: {tail[-3000:]}")
        return self

    def _read(self, proc: subprocess.Popen) -> None:
        with open(self.log_path, "a", encoding="utf-8") as log:
            for line in proc.stdout:
                now = time.time()
                log.write(f"{now:.3f} {line}")
                log.flush()
                with self._changed:
                    self.lines.append((now, line))
                    self._changed.notify_all()
        with self._changed:
            self._changed.notify_all()

    def wait_for(self, text: str | Callable[[str], bool], after: float, timeout_s: float) -> float | None:
        """The wall time of the first line since ``after`` that holds ``text`` (or passes it, a
        predicate), waiting up to ``timeout_s``; None if none came (or the process ended first)."""
        matches = text if callable(text) else (lambda line: text in line)
        deadline = time.monotonic() + timeout_s
        seen = 0
        with self._changed:
            while True:
                for when, line in self.lines[seen:]:
                    if when >= after and matches(line):
                        return when
                seen = len(self.lines)
                left = deadline - time.monotonic()
                if left <= 0 or not self.alive and seen == len(self.lines):
                    if not self.alive:  # its last lines may still be on their way
                        self._changed.wait(min(max(left, 0.0), 0.2))
                        if len(self.lines) > seen:
                            continue
                    return None
                self._changed.wait(min(left, 0.1))

    def lines_since(self, after: float) -> list[tuple[float, str]]:
        with self._changed:
            return [(when, line) for when, line in self.lines if when >= after]

    def tell(self, *lines: str) -> None:
        """Type ``lines`` at its standard input (``stdin=True``)."""
        for line in lines:
            self.proc.stdin.write(line + "\n")
        self.proc.stdin.flush()

    def pause(self) -> None:
        os.kill(self.proc.pid, signal.SIGSTOP)

    def resume(self) -> None:
        os.kill(self.proc.pid, signal.SIGCONT)

    def kill(self) -> None:
        if self.alive:
            self.proc.kill()
        if self.proc is not None:
            self.proc.wait()

    def stop(self, timeout_s: float = 10.0) -> None:
        """SIGTERM (a bridge withdraws its token), SIGKILL if it lingers."""
        if self.alive:
            self.resume()  # a stopped process cannot act on SIGTERM
            self.proc.terminate()
            try:
                self.proc.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self.kill()
