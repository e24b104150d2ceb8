"""Worker processes for ``lfp reproduce``: commands (a training, ``lfp evaluate``) run side by
side, each as soon as the jobs it needs have finished, with their progress on the user's
terminal the whole way.

Each job is one command whose output goes to its own log file: an ``lfp`` command
(:func:`lfp_command`) or a call of a library function in a process of its own
(:func:`call_command`). The pool reads that output as it comes: the last line (or progress-bar
update) of every running job is shown on one status line, rewritten in place on a terminal and
printed every ``every_s`` seconds otherwise (a log, CI), and each job's end is reported with its
last line.

Where they run is the executor (:data:`EXECUTORS`): ``local``, processes of this machine (the
default; nothing of Ray is imported), or ``ray``, every job a Ray task on a cluster's nodes
(:mod:`lfp_baxter.lfp.runtime.executors.ray_jobs`), with the same logs, status line, order and errors.
"""

from __future__ import annotations

import importlib
import os
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

from lfp_baxter.lfp.runtime.executors import EXECUTORS  # where run_jobs runs the jobs: processes here, or tasks of a Ray cluster

__all__ = ["EXECUTORS", "Job", "WorkerError", "call_command", "check_jobs", "job_environment", "lfp_command",
           "run_jobs"]


def lfp_command(*arguments: str) -> list[str]:
    """The command line of ``lfp ARGUMENTS`` in this Python environment."""
    return [sys.executable, "-m", "lfp_baxter.lfp.app.cli", *arguments]


def call_command(target: str, *arguments: str) -> list[str]:
    """The command line that calls ``target`` ("package.module:function") with the string
    ``arguments`` in a process of its own, in this Python environment; the function's return
    value is the process's exit status."""
    module, _, function = target.partition(":")
    if not module or not function:
        raise ValueError(f"a worker's target is 'package.module:function', got {target!r}")
    return [sys.executable, "-m", "lfp_baxter.lfp.runtime.job_graph", target, *arguments]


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


class _Status:
    """The status line: what every running job printed last."""

    def __init__(self, every_s: float, stream=None):
        self.stream = stream or sys.stderr
        self.every_s = every_s
        self.interactive = self.stream.isatty()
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


def _follow(process: subprocess.Popen, job: Job, log) -> None:
    """Copy the job's output into its log, keeping its latest line."""
    pending = b""
    while True:
        chunk = process.stdout.read1(4096) if hasattr(process.stdout, "read1") else process.stdout.read(4096)
        if not chunk:
            break
        log.write(chunk)
        log.flush()
        pending, line = latest_line(pending, chunk)
        if line is not None:
            job.status = line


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


def failure(failed: dict[str, Path]) -> WorkerError:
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


def schedule(jobs: Sequence[Job], workers: int, launcher: Launcher, status: _Status,
             on_start: Callable[[Job], None] | None = None, on_done: Callable[[Job], None] | None = None) -> None:
    """Run ``jobs`` through ``launcher``, at most ``workers`` at a time, each once everything it
    ``needs`` has finished, in the order given among those ready; the status line shows them all.
    Raises :class:`WorkerError` naming every failed job (a job whose needs failed is not started)."""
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
        raise failure(failed)


class _Processes:
    """The local executor: every job a process of this machine, its output read as it comes."""

    def __init__(self, threads: int) -> None:
        self.env = {**os.environ, **job_environment(threads)}
        self.running: dict[str, tuple[Job, subprocess.Popen, threading.Thread, object]] = {}

    def start(self, job: Job) -> None:
        job.log.parent.mkdir(parents=True, exist_ok=True)
        log = open(job.log, "wb")
        process = subprocess.Popen(job.command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=self.env)
        reader = threading.Thread(target=_follow, args=(process, job, log), daemon=True)
        reader.start()
        self.running[job.label] = (job, process, reader, log)

    def finished(self) -> list[tuple[Job, int | None, str]]:
        time.sleep(0.2)
        ended = []
        for label, (job, process, reader, log) in list(self.running.items()):
            if process.poll() is None:
                continue
            reader.join()
            log.close()
            del self.running[label]
            ended.append((job, process.returncode, ""))
        return ended

    def stop(self) -> None:
        for _, process, _, log in self.running.values():
            process.kill()
            process.wait()
            log.close()


def run_jobs(jobs: Sequence[Job], workers: int, threads: int, every_s: float = 30.0,
             on_start: Callable[[Job], None] | None = None, on_done: Callable[[Job], None] | None = None,
             executor: str = "local") -> None:
    """Run ``jobs``, at most ``workers`` at a time, each once everything it ``needs`` has finished,
    in the order given among those ready, each on ``threads`` threads. Raises :class:`WorkerError`
    naming every failed job (a job whose needs failed is not started). ``executor`` "ray" runs
    them as tasks of a Ray cluster (:func:`lfp_baxter.lfp.runtime.executors.ray_jobs.run_jobs_on_ray`)."""
    if executor not in EXECUTORS:
        raise ValueError(f"unknown executor {executor!r}; expected one of: {', '.join(EXECUTORS)}")
    check_jobs(jobs)
    if executor == "ray":
        from lfp_baxter.lfp.runtime.executors.ray_jobs import run_jobs_on_ray

        return run_jobs_on_ray(jobs, workers, threads, every_s, on_start, on_done)
    schedule(jobs, workers, _Processes(threads), _Status(every_s if not sys.stderr.isatty() else 1.0),
             on_start, on_done)


def _call(argv: list[str]) -> int:
    """What :func:`call_command`'s process runs: import the target and call it."""
    module, _, function = argv[0].partition(":")
    return getattr(importlib.import_module(module), function)(*argv[1:])


if __name__ == "__main__":
    sys.exit(_call(sys.argv[1:]))
