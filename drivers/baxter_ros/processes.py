"""A ROS master and the Baxter stand-in as child processes, for tests, benchmarks and launch scripts.

Each on a free loopback port of its own, so that several can run side by side and none meets a
master it did not start.
"""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
import xmlrpc.client
from collections.abc import Iterator
from contextlib import contextmanager

from lfp_baxter.drivers.baxter_ros.ros_python import rosmaster_command
from lfp_baxter.drivers.zenoh_remote.bridge.process import ROOT, free_port, stop_bridge

__all__ = ["ros_environment", "rosmaster", "start_stand_in", "stop_process", "tell"]

stop_process = stop_bridge  # SIGTERM, then SIGKILL if it lingers


def ros_environment(master_uri: str) -> dict[str, str]:
    """The environment of a ROS node that uses ``master_uri``, on loopback."""
    return {**os.environ, "ROS_MASTER_URI": master_uri, "ROS_IP": "127.0.0.1", "ROS_HOSTNAME": "127.0.0.1",
            "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"), "PYTHONUNBUFFERED": "1"}


@contextmanager
def rosmaster(port: int | None = None, timeout_s: float = 20.0) -> Iterator[str]:
    """A real ``rosmaster`` on ``port`` (default: a free one); yields its URI, stops it afterwards."""
    port = port or free_port()
    uri = f"http://127.0.0.1:{port}/"
    proc = subprocess.Popen([*rosmaster_command(), "-p", str(port)], env=ros_environment(uri),
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + timeout_s
        while True:
            try:
                code, _, _ = xmlrpc.client.ServerProxy(uri).getSystemState("/lfp")
                if code == 1:
                    break
            except OSError:
                pass
            if proc.poll() is not None:
                raise RuntimeError(f"rosmaster exited with {proc.returncode}: {proc.stderr.read()[-2000:]}")
            if time.monotonic() > deadline:
                raise RuntimeError(f"rosmaster did not answer on {uri} within {timeout_s:g} s")
            time.sleep(0.05)
        yield uri
    finally:
        stop_process(proc)


def start_stand_in(master_uri: str, *extra: str, timeout_s: float = 120.0, log=None) -> subprocess.Popen:
    """Start ``lfp baxter-sim --console`` against ``master_uri`` and return once it says it is
    ready; ``tell(proc, "estop")`` then writes to its console. ``log``: a file its output is
    copied to (default: dropped)."""
    proc = subprocess.Popen([sys.executable, "-m", "lfp_baxter.lfp.app.cli", "baxter-sim", "--console", *extra], cwd=ROOT,
                            env=ros_environment(master_uri), stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    deadline = time.monotonic() + timeout_s
    lines: list[str] = []

    def drain() -> None:
        for line in proc.stdout:
            if log is not None:
                log.write(line)
                log.flush()

    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        lines.append(line)
        if line.startswith("baxter-sim: ready"):
            threading.Thread(target=drain, daemon=True).start()
            return proc
        if proc.poll() is not None and not line:
            raise RuntimeError(f"the stand-in exited with {proc.returncode}: {''.join(lines)[-3000:]}")
    proc.kill()
    raise RuntimeError(f"the stand-in was not ready within {timeout_s:.0f} s: {''.join(lines)[-3000:]}")


def tell(stand_in: subprocess.Popen, *lines: str) -> None:
    """Type ``lines`` at a stand-in's console (``--console``): faults and the operator's actions."""
    for line in lines:
        stand_in.stdin.write(line + "\n")
    stand_in.stdin.flush()
