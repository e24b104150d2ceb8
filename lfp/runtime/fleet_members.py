"""The members of a fleet (:mod:`lfp_baxter.lfp.runtime.fleet`): a driver in this process, or one in a child process
of its own, and how a robot that faults leaves the fleet. Every driver is opened by the
application's :data:`DriverOpener` (``lfp_baxter.lfp.app.backends.open_driver``), handed in: the
library never imports a backend.

* :class:`ProcessRobot`: a driver (by its spec) in a child process of its own, what
  :meth:`lfp_baxter.lfp.runtime.fleet.Fleet.open` makes of every spec. A simulation needs one: MuJoCo's OpenGL
  context belongs to the thread that made it. A remote robot needs one too: its client plans the
  arm's motion, removes the arm from the images and runs the policy, and two such clients in one
  interpreter starve each other's heartbeat (measured: the bridge's 0.3 s watchdog stopped a
  pick-and-place, frames went stale). It builds its own policy there, so the policy's recipe
  (``make_policy``) must be picklable (:class:`lfp_baxter.lfp.policy.checkpoint_policy.CheckpointPolicy` is),
  and so must the opener (a module-level function is, by reference).
* :class:`DriverRobot`: a driver object in this process (what the child runs, and what a caller
  with a connected driver may pass).
"""

from __future__ import annotations

import multiprocessing
import sys
import traceback
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import torch

from lfp_baxter.core.errors import DriverError
from lfp_baxter.core.grid import Cell
from lfp_baxter.core.robot import Robot
from lfp_baxter.lfp.policy.action_selection import Policy
from lfp_baxter.lfp.tasks.catalogue import Task
from lfp_baxter.lfp.evaluation.trajectory import TrajectoryResult, run_trajectory

__all__ = ["DriverOpener", "DriverRobot", "FleetError", "FleetMember", "PolicyFactory", "ProcessRobot", "RobotLost"]

#: How the library gets a driver: ``open_driver(spec, calibration_dir)``, a configured (not yet
#: connected) driver for a driver spec (``lfp_baxter.core.driver_spec``), ValueError for a bad one.
#: The application hands it in (``lfp_baxter.lfp.app.backends.open_driver``); it is called in
#: child processes and Ray actors too, so it must pickle: a module-level function does.
DriverOpener = Callable[[str, Path | None], Robot]

#: What a robot builds its policy from, for one task: ``make_policy(driver, task)``. The driver
#: gives the robot's own camera (its view of the grid).
PolicyFactory = Callable[[object, Task], Policy]


class RobotLost(Exception):
    """The robot left the fleet; the message says why."""


class FleetError(RuntimeError):
    """The evaluation cannot go on: no robot is left, or a robot hit a bug (not a fault)."""


def remote_reply(work, *arguments) -> tuple[str, object]:
    """What a robot in another process or on a Ray actor answers for ``work(*arguments)``:
    ``("done", result)``, ``("lost", why)`` (the robot faulted) or ``("error", traceback)`` (a bug)."""
    try:
        return "done", work(*arguments)
    except RobotLost as lost:
        return "lost", str(lost)
    except Exception:  # noqa: BLE001 - handed back whole, to stop the evaluation with its traceback
        return "error", traceback.format_exc(limit=8)


def reply_payload(robot: str, kind: str, payload):
    """The result a :func:`remote_reply` carries, or the error it stands for."""
    if kind == "lost":
        raise RobotLost(payload)
    if kind == "error":
        raise FleetError(f"robot {robot}: {payload}")
    return payload


class FleetMember(ABC):
    """One member of a fleet: connects once, then runs trajectories of one evaluation at a time."""

    name: str

    @abstractmethod
    def connect(self) -> None:
        """Connect to the robot; :class:`RobotLost` if it cannot."""

    @abstractmethod
    def begin(self, make_policy: PolicyFactory, task: Task) -> None:
        """Build this robot's policy for ``task`` (a new evaluation)."""

    @abstractmethod
    def run(self, start: Cell, max_steps: int) -> TrajectoryResult:
        """One trajectory from ``start``, its result naming this robot; :class:`RobotLost` if the
        robot faulted and the trajectory must run elsewhere."""

    @abstractmethod
    def close(self) -> None: ...


class DriverRobot(FleetMember):
    """A driver in this process (connected already, or connected by :meth:`connect`)."""

    def __init__(self, name: str, driver) -> None:
        self.name, self.driver = name, driver
        self.policy: Policy | None = None
        self.task: Task | None = None

    def connect(self) -> None:
        try:
            self.driver.connect()
        except DriverError as error:
            raise RobotLost(f"could not connect: {type(error).__name__}: {error}") from None

    def begin(self, make_policy: PolicyFactory, task: Task) -> None:
        try:
            self.policy, self.task = make_policy(self.driver, task), task
        except DriverError as error:  # the robot could not describe its camera
            raise RobotLost(f"{type(error).__name__}: {error}") from None

    def run(self, start: Cell, max_steps: int) -> TrajectoryResult:
        result = run_trajectory(self.driver, self.policy, self.task, start, max_steps=max_steps)
        if result.error is not None:
            if result.robot_fault:  # lost, hung or stale: the trajectory is no verdict on the policy
                raise RobotLost(f"robot fault: {result.error}")
            try:
                self.driver.recover()
            except DriverError as error:
                raise RobotLost(f"{result.error}; then it could not recover: {type(error).__name__}: {error}") from None
            # The robot is back: the trajectory failed for a task reason and counts as a failure.
            print(f"evaluate: {self.name}: {self.task.name} {result.mode} from {start}: {result.error}; "
                  "recovered the driver", file=sys.stderr, flush=True)
        return replace(result, robot=self.name)

    def close(self) -> None:
        self.driver.close()


class ProcessRobot(FleetMember):
    """A driver (by its spec, opened by ``open_driver`` there) in a child process of its own.

    The child runs a :class:`DriverRobot`; what it answers comes back through a pipe. A child that
    dies (or whose robot faults) is a lost robot; an exception there that is not a driver fault
    (a bug, a bad checkpoint) is a :class:`FleetError` here, with the child's traceback."""

    def __init__(self, name: str, spec: str, open_driver: DriverOpener, calibration_dir: Path | None = None,
                 threads: int = 1) -> None:
        self.name, self.spec = name, spec
        context = multiprocessing.get_context("spawn")  # no fork: torch's and Zenoh's threads do not survive one
        self._conn, child = context.Pipe()
        self._process = context.Process(target=_serve_robot, name=f"lfp-robot-{name}", daemon=True,
                                        args=(child, name, spec, open_driver, calibration_dir, threads))
        self._process.start()
        child.close()

    def connect(self) -> None:
        self._ask(("connect",))

    def begin(self, make_policy: PolicyFactory, task: Task) -> None:
        self._ask(("begin", make_policy, task))

    def run(self, start: Cell, max_steps: int) -> TrajectoryResult:
        return self._ask(("run", start, max_steps))

    def close(self) -> None:
        if self._process.is_alive():
            try:
                self._conn.send(("close",))
            except OSError:
                pass
            self._process.join(30)
        if self._process.is_alive():
            self._process.kill()
            self._process.join()
        self._conn.close()

    def _ask(self, message: tuple):
        try:
            self._conn.send(message)
            while not self._conn.poll(0.2):
                if not self._process.is_alive() and not self._conn.poll():
                    raise EOFError
            kind, payload = self._conn.recv()
        except (EOFError, OSError):
            self._process.join(5)
            raise RobotLost(f"its process ended (exit code {self._process.exitcode})") from None
        return reply_payload(self.name, kind, payload)


def _serve_robot(conn, name: str, spec: str, open_driver: DriverOpener, calibration_dir: Path | None,
                 threads: int) -> None:
    """The child process of a :class:`ProcessRobot`: answer its requests until told to close."""
    torch.set_num_threads(threads)
    robot = DriverRobot(name, open_driver(spec, calibration_dir))
    try:
        while True:
            try:
                request, *arguments = conn.recv()
            except EOFError:  # the fleet went away
                return
            if request == "close":
                return
            handler = {"connect": robot.connect, "begin": robot.begin, "run": robot.run}[request]
            conn.send(remote_reply(handler, *arguments))
    finally:
        robot.close()
