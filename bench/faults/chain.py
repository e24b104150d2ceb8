"""The two chains the fault suite breaks, as child processes it can kill, stop and start again.

* ``RosChain``: a real ``rosmaster``, the Baxter stand-in (``lfp baxter-sim --console``) and
  ``lfp bridge --backend baxter``;
* ``SimChain``: ``lfp bridge`` (the simulation in the bridge's process).

Each puts a ``LinkProxy`` in front of its bridge: the client (``lfp evaluate --driver
chain.url``) talks to the bridge through it. Every process keeps its port when started again
(the master's URI, the bridge's endpoint are what the others know). Logs: ``folder/NAME.log``,
each line with the wall time it came.
"""

from __future__ import annotations

import os
import sys
import time
import xmlrpc.client
from pathlib import Path

from bench.faults.link_proxy import LinkProxy
from bench.faults.logged_process import LoggedProcess
from lfp_baxter.drivers.baxter_ros.processes import ros_environment
from lfp_baxter.drivers.baxter_ros.ros_python import rosmaster_command
from lfp_baxter.drivers.zenoh_remote.bridge.process import ROOT, free_port

__all__ = ["CARRY_STARTED", "COMMAND_SUCCEEDED", "Chain", "RosChain", "SimChain", "lfp_command"]

#: The bridge's log line (``lfp -v bridge``) for a command that succeeded: "<kind> <id> succeeded".
COMMAND_SUCCEEDED = " succeeded"
#: Where the operator puts the puck back after a run stopped (the simulation's start cell).
PUCK_BACK = (0, 0)
#: The stand-in's line as a carry begins (``lfp_baxter.drivers.baxter_ros.stand_in.carry_faults``).
CARRY_STARTED = "baxter-sim: carry started"


def lfp_command(*args: str) -> list[str]:
    """``lfp ARGS`` run by this interpreter (the worktree's venv, whatever ``lfp`` is on the PATH)."""
    return [sys.executable, "-m", "lfp_baxter.lfp.app.cli", *args]


class Chain:
    """What both chains share: the processes by role, the proxy, the client's URL."""

    name = ""
    roles: tuple[str, ...] = ()

    def __init__(self, folder: Path, realtime_factor: float, robot_id: str) -> None:
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self.realtime_factor, self.robot_id = realtime_factor, robot_id
        self.bridge_port = free_port()
        self.proxy = LinkProxy(self.bridge_port)
        self.processes: dict[str, LoggedProcess] = {}

    @property
    def url(self) -> str:
        return f"zenoh://127.0.0.1:{self.proxy.port}/{self.robot_id}"

    @property
    def bridge(self) -> LoggedProcess:
        return self.processes["bridge"]

    def start(self) -> Chain:
        for role in self.roles:
            self.start_role(role)
        return self

    def start_role(self, role: str) -> None:
        self.processes[role].start()

    def ensure_up(self) -> list[str]:
        """Start again whatever is not running (in the chain's order); the roles started."""
        started = []
        for role in self.roles:
            if not self.processes[role].alive:
                self.start_role(role)
                started.append(role)
        if self.proxy.is_cut:
            self.proxy.restore()
        return started

    def reset_scene(self) -> None:
        """What the operator does after a run that stopped mid-carry: the puck back on the grid
        (an evaluation's start-up measures the puck where it lies)."""
        raise NotImplementedError

    def close(self) -> None:
        for role in reversed(self.roles):
            self.processes[role].stop()
        self.proxy.close()

    def __enter__(self) -> Chain:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()


class SimChain(Chain):
    name, roles = "sim", ("bridge",)

    def __init__(self, folder: Path, realtime_factor: float = 1.0, robot_id: str = "faultsim") -> None:
        super().__init__(folder, realtime_factor, robot_id)
        env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"), "PYTHONUNBUFFERED": "1"}
        self.processes["bridge"] = LoggedProcess(
            "bridge", lfp_command("-v", "bridge", "--port", str(self.bridge_port), "--robot-id", robot_id,
                                  "--realtime-factor", f"{realtime_factor:g}"),
            self.folder / "bridge.log", ready='"bridge"', env=env, cwd=ROOT)

    def reset_scene(self) -> None:
        self.bridge.stop()  # the simulation is the bridge's: a new one has the puck at its start
        self.ensure_up()


class RosChain(Chain):
    name, roles = "ros", ("rosmaster", "stand_in", "bridge")

    def __init__(self, folder: Path, realtime_factor: float = 1.0, robot_id: str = "faultros") -> None:
        super().__init__(folder, realtime_factor, robot_id)
        self.master_port = free_port()
        self.master_uri = f"http://127.0.0.1:{self.master_port}/"
        env = ros_environment(self.master_uri)
        self.processes["rosmaster"] = LoggedProcess(
            "rosmaster", [*rosmaster_command(), "-p", str(self.master_port)], self.folder / "rosmaster.log", env=env)
        self.processes["stand_in"] = LoggedProcess(
            "stand_in", lfp_command("baxter-sim", "--console", "--realtime-factor", f"{realtime_factor:g}"),
            self.folder / "stand_in.log", ready="baxter-sim: ready", env=env, cwd=ROOT, stdin=True)
        self.processes["bridge"] = LoggedProcess(
            "bridge", lfp_command("-v", "bridge", "--backend", "baxter", "--port", str(self.bridge_port),
                                  "--robot-id", robot_id),
            self.folder / "bridge.log", ready='"bridge"', env=env, cwd=ROOT)

    @property
    def stand_in(self) -> LoggedProcess:
        return self.processes["stand_in"]

    def reset_scene(self) -> None:
        self.ensure_up()
        asked = time.time()
        self.stand_in.tell(f"puck:{PUCK_BACK[0]},{PUCK_BACK[1]}")
        if self.stand_in.wait_for("done: puck:", asked, 30.0) is None:
            raise RuntimeError(f"the stand-in did not put the puck back (see {self.stand_in.log_path})")

    def start_role(self, role: str) -> None:
        super().start_role(role)
        if role == "rosmaster":
            _wait_for_master(self.master_uri, self.processes[role])


def _wait_for_master(uri: str, proc: LoggedProcess, timeout_s: float = 20.0) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            if xmlrpc.client.ServerProxy(uri).getSystemState("/lfp_fault_suite")[0] == 1:
                return
        except OSError:
            pass
        if not proc.alive:
            break
        time.sleep(0.05)
    raise RuntimeError(f"rosmaster did not answer on {uri} within {timeout_s:g} s (see {proc.log_path})")
