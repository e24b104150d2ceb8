"""The jobs of a job graph and when each runs: :class:`Job` (a command, its log, the jobs it
needs), :func:`schedule` (each job once those it needs have finished, at most ``workers`` at a
time) and the status line it keeps on the user's terminal the whole way.

Where a job runs is its :class:`Launcher`'s business: processes of this machine
(:mod:`lfp_baxter.lfp.runtime.job_graph`) or Ray tasks (:mod:`lfp_baxter.lfp.runtime.executors.ray_jobs`);
both read each job's output as it comes, with :func:`latest_line`.
"""

from __future__ import annotations

import os
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

__all__ = ["Job", "Launcher", "StatusLine", "WorkerError", "check_jobs", "end_message", "job_environment",
           "latest_line", "schedule"]

# A status line on a terminal is rewritten in place this often (seconds); elsewhere (a log, CI)
# it is printed every ``every_s`` seconds.
TERMINAL_EVERY_S = 1.0


@dataclass
class Job:
    """One command: ``label`` names it, ``needs`` the labels of jobs that must finish first."""

    label: str
    command: list[str]
    log: Path
    needs: tuple[str, ...] = ()
    status: str = field(default="", init=False)  # its latest line of output


class WorkerError(RuntimeError):
    """A worker failed; its log says why."""


class StatusLine:
    """The status line: what every running job printed last, on ``stream`` (default stderr)."""

    def __init__(self, every_s: float, stream=None):
        self.stream = stream or sys.stderr
        self.interactive = self.stream.isatty()
        self.every_s = TERMINAL_EVERY_S if self.interactive else every_s
        self.running: dict[str, Job] = {}
        self.started = time.perf_counter()
        self.lock = threading.Lock()
        self._shown = 0  # width of the line on screen (terminal only)

    def line(self) -> str:
        elapsed = time.perf_counter() - self.started
        parts = [f"{job.label}: {job.status[-70:] if job.status else 'starting'}" for job in self.running.values()]
        return f"[{elapsed / 60:4.1f} min] " + " | ".join(parts)

    def show(self) -> None:
        with self.lock:
            if not self.running:
                return
            text = self.line()
            if self.interactive:
                width = max(20, _terminal_columns() - 1)
                text = text[:width]
                self.stream.write("\r" + text + " " * max(0, self._shown - len(text)))
                self._shown = len(text)
            else:
                self.stream.write(f"reproduce: {text}\n")
            self.stream.flush()

    def message(self, text: str) -> None:
        """A line of its own (a job's end), above the status line."""
        with self.lock:
            if self.interactive and self._shown:
                self.stream.write("\r" + " " * self._shown + "\r")
                self._shown = 0
            self.stream.write(f"reproduce: {text}\n")
            self.stream.flush()


def _terminal_columns() -> int:
    try:
        return os.get_terminal_size(sys.stderr.fileno()).columns
    except OSError:
        return 120


def latest_line(pending: bytes, chunk: bytes) -> tuple[bytes, str | None]:
    """Output ``chunk`` after the unfinished line ``pending``: the new unfinished line, and the
    latest non-empty finished line in it, if any (tqdm ends its updates with \\r)."""
    pieces = (pending + chunk).replace(b"\r", b"\n").split(b"\n")
    pending = pieces.pop()
    for piece in reversed(pieces):
        text = piece.decode(errors="replace").strip()
        if text:
            return pending, text
    return pending, None


def check_jobs(jobs: Sequence[Job]) -> None:
    """ValueError unless the labels are unique and every job needs only others of ``jobs``."""
    labels = [job.label for job in jobs]
    unknown = {need for job in jobs for need in job.needs if need not in labels}
    if unknown or len(set(labels)) != len(labels):
        raise ValueError(f"jobs must have unique labels and need only each other: unknown {sorted(unknown)}")
    ordered: set[str] = set()
    while len(ordered) < len(jobs):  # every job reachable: no job needs itself, even through others
        free = {job.label for job in jobs if job.label not in ordered and set(job.needs) <= ordered}
        if not free:
            raise ValueError("jobs must not need themselves: a cycle among "
                             f"{sorted(job.label for job in jobs if job.label not in ordered)}")
        ordered |= free


def job_environment(threads: int) -> dict[str, str]:
    """What a job's process adds to the environment: its thread count, unbuffered output."""
    return {"OMP_NUM_THREADS": str(threads), "MKL_NUM_THREADS": str(threads), "PYTHONUNBUFFERED": "1"}


def end_message(job: Job, code: int | None, seconds: float, why: str = "") -> str:
    """The line that reports a job's end: done or failed, its time, its log's last line."""
    try:
        lines = job.log.read_text(errors="replace").replace("\r", "\n").strip().splitlines()
    except OSError:
        lines = []
    outcome = "done" if code == 0 else f"FAILED ({why or f'exit {code}'})"
    return f"{job.label}: {outcome} in {seconds:.0f} s{': ' + lines[-1] if lines else ''}"


def _failure(failed: dict[str, Path]) -> WorkerError:
    return WorkerError("; ".join(f"{label} failed, see {log}" for label, log in failed.items()))


class Launcher(Protocol):
    """Where the jobs run (:func:`schedule` decides when): the local processes here, or Ray's tasks
    (:mod:`lfp_baxter.lfp.runtime.executors.ray_jobs`)."""

    def start(self, job: Job) -> None:
        """Start ``job`` (its output into ``job.log``)."""

    def finished(self) -> list[tuple[Job, int | None, str]]:
        """The jobs that ended since the last call (waiting a moment when none did): each with
        its exit status (None: it never gave one) and why, where the status does not say. Also
        brings every running job's ``status`` up to date."""

    def stop(self) -> None:
        """Stop every job still running (the run was interrupted)."""


def schedule(jobs: Sequence[Job], workers: int, launcher: Launcher, every_s: float = 30.0,
             on_start: Callable[[Job], None] | None = None, on_done: Callable[[Job], None] | None = None) -> None:
    """Run ``jobs`` (checked by :func:`check_jobs`) through ``launcher``, at most ``workers`` at a
    time, each once everything it ``needs`` has finished, in the order given among those ready;
    the status line on stderr shows them all (every ``every_s`` seconds off a terminal). Raises
    :class:`WorkerError` naming every failed job (a job whose needs failed is not started)."""
    status = StatusLine(every_s)
    waiting, done, failed = list(jobs), set(), {}
    started: dict[str, float] = {}
    last_shown = time.perf_counter()
    try:
        while waiting or started:
            for job in [j for j in waiting if any(n in failed for n in j.needs)]:
                waiting.remove(job)
                failed[job.label] = job.log
                status.message(f"{job.label}: not started, a job it needs failed")
            while len(started) < workers:
                ready = next((j for j in waiting if all(n in done for n in j.needs)), None)
                if ready is None:
                    break
                waiting.remove(ready)
                ready.status = ""
                launcher.start(ready)
                started[ready.label] = time.perf_counter()
                status.running[ready.label] = ready
                if on_start is not None:
                    on_start(ready)
            for job, code, why in launcher.finished():
                del status.running[job.label]
                status.message(end_message(job, code, time.perf_counter() - started.pop(job.label), why))
                if code == 0:
                    done.add(job.label)
                    if on_done is not None:
                        on_done(job)
                else:
                    failed[job.label] = job.log
            if time.perf_counter() - last_shown >= status.every_s:
                status.show()
                last_shown = time.perf_counter()
    finally:
        if started:  # interrupted: stop the workers too
            launcher.stop()
    if failed:
        raise _failure(failed)
