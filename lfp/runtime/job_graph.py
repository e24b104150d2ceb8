"""Worker processes for ``lfp reproduce``: commands (a training, ``lfp evaluate``) run side by
side, each as soon as the jobs it needs have finished, with their progress on the user's
terminal the whole way.

Each job is one command whose output goes to its own log file: an ``lfp`` command
(:func:`lfp_command`) or a call of a library function in a process of its own
(:func:`call_command`). The pool reads that output as it comes: the last line (or progress-bar
update) of every running job is shown on one status line, rewritten in place on a terminal and
printed every ``every_s`` seconds otherwise (a log, CI), and each job's end is reported with its
last line (:mod:`lfp_baxter.lfp.runtime.job_schedule`: the jobs, when each runs, the status line).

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

from lfp_baxter.lfp.runtime.executors import EXECUTORS  # where run_jobs runs the jobs: processes here, or tasks of a Ray cluster
from lfp_baxter.lfp.runtime.executors.ray_jobs import run_jobs_on_ray
from lfp_baxter.lfp.runtime.job_schedule import Job, WorkerError, check_jobs, job_environment, latest_line, schedule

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
    check_jobs(jobs)  # before a Ray cluster is joined
    if executor == "ray":
        return run_jobs_on_ray(jobs, workers, threads, every_s, on_start, on_done)
    schedule(jobs, workers, _Processes(threads), every_s, on_start, on_done)


def _call(argv: list[str]) -> int:
    """What :func:`call_command`'s process runs: import the target and call it."""
    module, _, function = argv[0].partition(":")
    return getattr(importlib.import_module(module), function)(*argv[1:])


if __name__ == "__main__":
    sys.exit(_call(sys.argv[1:]))
