"""The job graph of :mod:`lfp_baxter.lfp.runtime.job_graph` on Ray: every :class:`~lfp_baxter.lfp.runtime.job_schedule.Job` (a training of one
predictor, an ``lfp evaluate``, ...) a Ray task, submitted once the jobs it ``needs`` have finished.

A task runs the job's command line in a process of its own inside a Ray worker, on whichever
node has the CPUs it asks for (``num_cpus`` = the job's threads), with its output into the job's
log file, as the local executor does. The driver reads those logs as they grow, so the status
line on the user's terminal shows every running job's latest line the whole way, and reports
each end as :func:`lfp_baxter.lfp.runtime.job_graph.run_jobs` does; a failed job ends the run with the same
:class:`~lfp_baxter.lfp.runtime.job_schedule.WorkerError` naming it and its log.

Every node must see the same paths: the Python environment (the commands name this one's
interpreter), the working directory (relative paths in the commands are resolved there), and
the data, models and output folders (one machine, or a shared filesystem). A task whose worker
or node dies is run again by Ray (``max_retries``): a job is idempotent (checkpoints and JSON
files are written atomically, an evaluation starts its log afresh), and the job's process dies
with its worker, so an old run never writes beside its retry.
"""

from __future__ import annotations

import ctypes
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from lfp_baxter.lfp.runtime.executors.ray_cluster import RayUnavailableError, connect
from lfp_baxter.lfp.runtime.job_schedule import Job, job_environment, latest_line, schedule

__all__ = ["MAX_RETRIES", "join", "run_jobs_on_ray"]

#: How often Ray runs a job again whose worker or node died (a job that fails is not retried).
MAX_RETRIES = 3

# What the driver passes on to a job's process on any node, besides its thread count: this
# project's settings and the rendering backend (a node's own environment is kept otherwise).
_PASSED_ON = ("MUJOCO_GL", "PYOPENGL_PLATFORM", "PYTHONPATH")


def join(address: str | None = None, progress: bool = True):
    """:func:`lfp_baxter.lfp.runtime.executors.ray_cluster.connect`, refusing at once a cluster address where nothing
    answers. Returns ``ray``."""
    _check_reachable(address or os.environ.get("RAY_ADDRESS") or None)
    return connect(address, progress=progress)


def _check_reachable(address: str | None) -> None:
    """Refuse a cluster address ("host:port") where nothing answers, at once (Ray itself would
    wait minutes for it)."""
    host, _, port = (address or "").rpartition(":")
    if not host or "://" in address or not port.isdigit():
        return
    try:
        socket.create_connection((host, int(port)), timeout=5).close()
    except OSError as error:
        raise RayUnavailableError(f"could not join the Ray cluster at {address}: nothing answers there ({error}); "
                                  "is its head started (ray start --head)?") from None


# Looked up before any fork: between fork and exec the child only calls it.
_PRCTL = ctypes.CDLL(None).prctl if sys.platform.startswith("linux") else None
_PR_SET_PDEATHSIG = 1


def _die_with_parent() -> None:
    """In the job's process, before it runs: be killed when the Ray worker that started it ends
    (a cancelled task, a worker that crashed), so no orphan runs beside a retry."""
    if _PRCTL is not None:
        _PRCTL(_PR_SET_PDEATHSIG, signal.SIGKILL)


def run_command(command: list[str], log: str, cwd: str, env: dict[str, str]) -> int:
    """What a job's Ray task runs: ``command`` in ``cwd`` with its output into ``log`` (truncated:
    a retry starts it afresh; a relative path is taken in ``cwd``, as the command's); its exit status."""
    log = Path(cwd, log)
    log.parent.mkdir(parents=True, exist_ok=True)
    with open(log, "wb") as out:
        process = subprocess.Popen(command, cwd=cwd, stdout=out, stderr=subprocess.STDOUT,
                                   env={**os.environ, **env}, preexec_fn=_die_with_parent)
        try:
            return process.wait()
        finally:  # the task was cancelled (KeyboardInterrupt in the worker): stop the job too
            if process.poll() is None:
                process.kill()
                process.wait()


class _Tail:
    """The growing end of a job's log, read by the driver for the status line."""

    def __init__(self, job: Job):
        self.job, self.offset, self.pending = job, 0, b""

    def read(self) -> None:
        try:
            with open(self.job.log, "rb") as log:
                if os.fstat(log.fileno()).st_size < self.offset:  # a retry started the log afresh
                    self.offset, self.pending = 0, b""
                log.seek(self.offset)
                chunk = log.read()
        except OSError:  # not created yet (the task waits for a node)
            return
        if not chunk:
            return
        self.offset += len(chunk)
        self.pending, line = latest_line(self.pending, chunk)
        if line is not None:
            self.job.status = line


class _RayTasks:
    """Every job a Ray task (:func:`run_command`), its log's growing end read here for the status line."""

    def __init__(self, ray, threads: int) -> None:
        self.ray = ray
        self.remote = ray.remote(num_cpus=threads, max_retries=MAX_RETRIES, retry_exceptions=False)(run_command)
        self.env = {**{k: v for k, v in os.environ.items() if k in _PASSED_ON or k.startswith("LFP_")},
                    **job_environment(threads)}
        self.cwd = os.getcwd()
        self.running: dict = {}  # Ray's reference -> (job, its log's tail)

    def start(self, job: Job) -> None:
        reference = self.remote.options(name=job.label).remote(list(job.command), str(job.log), self.cwd, self.env)
        self.running[reference] = (job, _Tail(job))

    def finished(self) -> list[tuple[Job, int | None, str]]:
        ray = self.ray
        ready = ray.wait(list(self.running), num_returns=len(self.running), timeout=0.2)[0] if self.running else []
        if not self.running:
            time.sleep(0.2)
        ended = []
        for reference in ready:
            job, tail = self.running.pop(reference)
            tail.read()
            try:
                ended.append((job, ray.get(reference), ""))
            except ray.exceptions.RayError as error:  # its worker or node died past the retries, ...
                ended.append((job, None, f"ray: {type(error).__name__}: {str(error).strip().splitlines()[0][:200]}"))
        for _, tail in self.running.values():
            tail.read()
        return ended

    def stop(self) -> None:
        for reference in self.running:  # and their processes die with their workers
            self.ray.cancel(reference, force=True)


def run_jobs_on_ray(jobs: Sequence[Job], workers: int, threads: int, every_s: float = 30.0,
                    on_start: Callable[[Job], None] | None = None, on_done: Callable[[Job], None] | None = None,
                    address: str | None = None) -> None:
    """:func:`lfp_baxter.lfp.runtime.job_graph.run_jobs` with every job a Ray task: at most ``workers`` submitted at a
    time (Ray places them where ``threads`` CPUs are free), each once what it needs has finished,
    in the order given among those ready. Interrupted, it cancels the tasks (their processes end)."""
    ray = join(address)
    schedule(jobs, workers, _RayTasks(ray, threads), every_s, on_start, on_done)
