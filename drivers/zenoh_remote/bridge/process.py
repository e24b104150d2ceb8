"""``lfp bridge`` as a child process: for tests, benchmarks and scripts that need a bridge they
can start, kill and restart (a bridge in another process is what a real deployment has)."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[3]


def free_port() -> int:
    """A TCP port on loopback that nothing listens on now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_bridge(port: int, robot_id: str, *extra: str, timeout_s: float = 120.0,
                 env: dict[str, str] | None = None) -> subprocess.Popen:
    """Start ``lfp bridge`` (``--backend sim`` unless ``extra`` says otherwise) and return once it
    says it serves (it prints one JSON line). ``env``: its environment (default: this process's)."""
    proc = subprocess.Popen([sys.executable, "-m", "lfp_baxter.lfp.app.cli", "bridge", "--port", str(port), "--robot-id", robot_id,
                             *extra], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            env={**(os.environ if env is None else env),
                                 "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")})
    deadline = time.monotonic() + timeout_s
    lines = []
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        lines.append(line)
        if line.startswith("{") and '"bridge"' in line:
            threading.Thread(target=proc.stdout.read, daemon=True).start()  # keep draining its output
            return proc
        if proc.poll() is not None and not line:
            raise RuntimeError(f"the bridge exited with {proc.returncode}: {''.join(lines)[-2000:]}")
    proc.kill()
    raise RuntimeError(f"the bridge did not start within {timeout_s:.0f} s: {''.join(lines)[-2000:]}")


def stop_bridge(proc: subprocess.Popen, timeout_s: float = 10.0) -> None:
    """SIGTERM (the bridge withdraws its token and closes), then SIGKILL if it lingers."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
