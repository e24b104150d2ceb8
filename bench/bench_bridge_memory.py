"""The sim bridge's memory over client sessions: what the soak saw grow, taken apart.

    MUJOCO_GL=egl python bench/bench_bridge_memory.py [--sessions 6] [--moves 1]

Serves ``lfp bridge --backend sim --realtime-factor 0`` in a process of its own and, one after
another, opens client sessions (``ZenohHardware``) that each do one kind of work and close:
camera frames only; a reset of the puck and the empty scene; ``--moves`` pairs of small
trajectories. After each session, the bridge's resident memory (VmRSS). Writes the "Bridge
memory over sessions" section of docs/benchmarks.md. Run it alone: the machine has 2 cores.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")
ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench.report import machine, write_section  # noqa: E402
from lfp_baxter.core.grid import Cell  # noqa: E402
from lfp_baxter.core.types import JointTrajectory  # noqa: E402
from lfp_baxter.drivers.zenoh_remote.bridge.process import free_port  # noqa: E402
from lfp_baxter.drivers.zenoh_remote.client.hardware import ZenohHardware  # noqa: E402
from lfp_baxter.drivers.zenoh_remote.client.settings import ZenohLink  # noqa: E402

OUTWARD = np.array([-0.05, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])  # a small turn of s0 away from the body, and back


def cosine_move(names, q0: np.ndarray, q1: np.ndarray, duration: float) -> JointTrajectory:
    """Rest to rest from ``q0`` to ``q1`` in ``duration``, sampled every 10 ms."""
    t = np.linspace(0.0, duration, int(round(duration / 0.01)) + 1)
    phase, d = np.pi * t / duration, q1 - q0
    velocities = np.outer(np.sin(phase) * np.pi / (2 * duration), d)
    velocities[-1] = 0.0
    return JointTrajectory(names, t, q0 + np.outer((1 - np.cos(phase)) / 2, d), velocities,
                           np.outer(np.cos(phase) * (np.pi / duration) ** 2 / 2, d))


def rss_mb(pid: int) -> float:
    status = Path(f"/proc/{pid}/status").read_text()
    return int(status.split("VmRSS:")[1].split()[0]) / 1024


def session_work(kind: str, moves: int):
    def frames(hw):
        for _ in range(10):
            hw.camera_frame(max_age_s=5.0)

    def scene(hw):
        hw.reset_puck(Cell(3, 3))
        hw.empty_scene()

    def motion(hw):
        for _ in range(moves):
            for sign in (1, -1):
                q = hw.arm_position()
                hw.follow(cosine_move(hw.arm_joint_names, q, q + sign * OUTWARD, 0.3))

    return {"frames": frames, "scene": scene, "motion": motion}[kind]


def measure(kind: str, sessions: int, moves: int) -> list[float]:
    """The bridge's RSS (MB) when it is up, then after each of ``sessions`` sessions of ``kind``."""
    port = free_port()
    bridge = subprocess.Popen([sys.executable, "-m", "lfp_baxter.lfp.app.cli", "bridge", "--backend", "sim",
                               "--port", str(port), "--robot-id", "memory", "--realtime-factor", "0"],
                              cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    link = ZenohLink(robot_id="memory", endpoint=f"tcp/127.0.0.1:{port}", connect_timeout_s=60.0)
    work, figures = session_work(kind, moves), []
    try:
        for number in range(sessions + 1):
            hw = ZenohHardware(link)
            hw.open()
            if number:  # the first session only waits for the bridge to be up
                work(hw)
            hw.close()
            time.sleep(1.0)
            figures.append(rss_mb(bridge.pid))
            print(f"bridge memory: {kind}: {'up' if not number else f'after session {number}'}: "
                  f"{figures[-1]:.0f} MB", file=sys.stderr, flush=True)
    finally:
        bridge.terminate()
        bridge.wait(10)
    return figures


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sessions", type=int, default=6)
    parser.add_argument("--moves", type=int, default=1, help="pairs of trajectories per motion session")
    args = parser.parse_args(argv)
    rows = []
    for kind in ("frames", "scene", "motion"):
        figures = measure(kind, args.sessions, args.moves)
        growth = (figures[-1] - figures[2]) / max(1, len(figures) - 3)  # past the first two sessions' warm-up
        rows.append(f"| {kind} | {' / '.join(f'{f:.0f}' for f in figures)} | {growth:+.1f} |")
    body = (f"`python bench/bench_bridge_memory.py --sessions {args.sessions} --moves {args.moves}` on {machine()}: "
            "`lfp bridge --backend sim` in its own process, client sessions one after another, each doing one kind "
            "of work (10 camera frames; a puck reset and the empty scene; "
            f"{args.moves} pair(s) of 0.05 rad trajectories), the bridge's RSS (MB) when up and after each session.\n\n"
            "| session | RSS MB, up / after each | MB per session past the second |\n|---|---|---|\n"
            + "\n".join(rows) + "\n\nThe soak's bridge grew too (docs/hardware.md, \"Soak through the ROS chain\"); "
            "where the memory goes is not yet known.")
    write_section("Bridge memory over sessions", body)
    print(body)
    return 0


if __name__ == "__main__":
    sys.exit(main())
