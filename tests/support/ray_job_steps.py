"""Library functions for the jobs of tests/integration/test_ray_jobs.py, run by ``lfp_baxter.lfp.runtime.job_graph.call_command``
in a process of their own (the local executor's, or one a Ray worker started)."""

import os
import signal
import sys
import time
from pathlib import Path


def stamp(path: str, text: str, sleep: str = "0", after: str = "") -> int:
    """Write to ``path`` when this started and ended, with the content of ``after``'s file (so a
    job that ran too early shows it) and which process started this one; print progress as tqdm."""
    out = Path(path)
    with out.open("a") as f:
        f.write(f"start {time.time()}\nparent {os.getppid()}\n")
    for k in range(4):
        print(f"step {k}/4", end="\r", flush=True)
        time.sleep(float(sleep))
    seen = Path(after).read_text().splitlines()[0] if after else "-"
    with out.open("a") as f:
        f.write(f"saw {seen}\nend {time.time()}\n")
    print(text, flush=True)
    return 0


def fail(text: str) -> int:
    print(text, flush=True)
    return 3


def crash_once(path: str) -> int:
    """The first time: kill the worker process that started this one (as if its node died); then
    run normally. ``path`` lists every attempt's parent."""
    out = Path(path)
    attempts = out.read_text().splitlines() if out.exists() else []
    with out.open("a") as f:
        f.write(f"{os.getppid()}\n")
    print(f"attempt {len(attempts) + 1}", flush=True)
    if not attempts:
        os.kill(os.getppid(), signal.SIGKILL)
        time.sleep(30)  # killed with its parent (the job's process dies with its worker)
        return 4
    return 0


def forever(path: str) -> int:
    while True:
        Path(path).write_text(str(time.time()))
        time.sleep(0.05)


if __name__ == "__main__":
    sys.exit(2)
