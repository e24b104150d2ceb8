"""One evaluation over several robots: the starts spread over a fleet, the results as one robot's.

A :class:`Fleet` holds one :class:`FleetMember` per driver spec and runs every start of an evaluation on
whichever robot is free (one queue, one thread per robot). The policy is deterministic given its
predictors, so a start gives the same trajectory on any of a set of identical robots: the results
come back in the order of the starts, and the JSON-lines log holds them in that order too, equal
line for line to one robot's but for the ``robot`` each line names. (The scores are as close as
one robot's own repeated passes: with real arm motion the puck comes to rest a hair's breadth
apart run to run, which moves the scores in their last digits; the networks must run on as many torch threads,
``lfp evaluate --threads``, or the sums' order changes their last bits too.)

A robot that faults leaves the fleet. A trajectory that ended in a robot fault
(``lfp_baxter.core.errors.RobotFaultError``: a lost connection, ``NotConnectedError``; a robot that stopped
answering in time, ``DriverTimeoutError``, as a bridge that hangs with its liveliness token still
up does; stale or re-served camera frames or joint states, ``StaleFrameError``), or in a driver
error the robot cannot ``recover()`` from, is not a result: its start goes back to the front of
the queue for the others, to be run again from scratch, and the fleet's report names the robot
and why it left (the error's class and message). A trajectory that failed for a task reason (the
arm could not move the puck, a ``MotionError``, and the robot recovered) is a failure result, as
in :func:`lfp_baxter.lfp.evaluation.evaluate.evaluate`. The evaluation ends in a :class:`FleetError` only when no robot
is left for the starts still to run.

Each robot is driven from a fleet thread: a driver in a child process of its own
(:class:`ProcessRobot`, what :meth:`Fleet.open` makes of every spec, opened there by the
application's ``open_driver``) or one in this process (:class:`DriverRobot`);
:mod:`lfp_baxter.lfp.runtime.fleet_members` says why each. ``--executor ray`` makes the
robots Ray actors (:mod:`lfp_baxter.lfp.runtime.executors.ray_fleet`, pinned to their workstations by custom
resources) and runs this same fleet over them.
"""

from __future__ import annotations

import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from contextlib import nullcontext
from dataclasses import dataclass
from pathlib import Path

from lfp_baxter.core.driver_spec import SimSpec, parse_driver_spec
from lfp_baxter.core.grid import Cell
from lfp_baxter.lfp.policy.checkpoint_policy import CheckpointPolicy, room_normaliser
from lfp_baxter.lfp.runtime.fleet_members import (DriverOpener, DriverRobot, FleetError, FleetMember, PolicyFactory,
                                                  ProcessRobot, RobotLost)
from lfp_baxter.lfp.tasks.catalogue import Task
from lfp_baxter.lfp.evaluation.trajectory import TrajectoryResult

__all__ = ["CheckpointPolicy", "DriverOpener", "DriverRobot", "Fleet", "FleetError", "FleetMember", "PolicyFactory",
           "ProcessRobot", "RobotLost", "RobotTally", "robot_names", "room_normaliser"]


@dataclass
class RobotTally:
    """What one robot did: the starts it ran (over every evaluation), and why it left, if it did."""

    name: str
    starts: int = 0
    dropped: str | None = None

    def to_dict(self) -> dict:
        return {"name": self.name, "starts": self.starts, "dropped": self.dropped}


class _OrderedLog:
    """Appends results to a JSON-lines log in the order of the starts, though robots finish out of
    order: a result waits until those before it are written. :meth:`close` writes what is still
    waiting, so a run that stops keeps every line it finished."""

    def __init__(self, log) -> None:
        self.log, self.next, self.waiting = log, 0, {}

    def add(self, index: int, result: TrajectoryResult) -> None:
        self.waiting[index] = result
        while self.next in self.waiting:
            self._write(self.waiting.pop(self.next))
            self.next += 1

    def close(self) -> None:
        for index in sorted(self.waiting):
            self._write(self.waiting.pop(index))

    def _write(self, result: TrajectoryResult) -> None:
        if self.log is not None:
            self.log.write(result.to_json() + "\n")
            self.log.flush()


class Fleet:
    """Robots that share evaluations. Use as a context manager (closes every robot)."""

    def __init__(self, robots: Sequence[FleetMember]) -> None:
        names = [r.name for r in robots]
        if not robots or len(set(names)) != len(names):
            raise ValueError(f"a fleet needs at least one robot and unique names, got {names}")
        self.robots = list(robots)
        self.tallies = {r.name: RobotTally(r.name) for r in robots}

    @classmethod
    def open(cls, specs: Sequence[str], calibration_dir: Path | None = None, threads: int = 1,
             progress: bool = True, *, open_driver: DriverOpener) -> Fleet:
        """A fleet of one robot per driver spec, each opened by ``open_driver`` in a process of
        its own (``threads`` torch threads there), connected side by side. A robot that cannot
        connect is left out (the report says why); none at all is a :class:`FleetError`."""
        names = robot_names(specs)
        for spec in specs:  # a bad spec fails now, before any process starts
            open_driver(spec, calibration_dir)
        robots = [ProcessRobot(name, spec, open_driver, calibration_dir, threads) for name, spec in zip(names, specs)]
        if progress:
            print(f"fleet: connecting {len(robots)} robots: {', '.join(names)}", file=sys.stderr, flush=True)
        return cls.connected(robots, progress)

    @classmethod
    def connected(cls, robots: Sequence[FleetMember], progress: bool = True) -> Fleet:
        """A fleet of ``robots``, every one connected; closed again if one fails to."""
        fleet = cls(robots)
        try:
            fleet._on_every_robot(lambda robot: robot.connect(), "connect", progress)
        except BaseException:
            fleet.close()
            raise
        return fleet

    @property
    def active(self) -> list[FleetMember]:
        return [r for r in self.robots if self.tallies[r.name].dropped is None]

    def report(self) -> list[dict]:
        """Every robot: its name, the starts it ran and, if it left the fleet, why."""
        return [self.tallies[r.name].to_dict() for r in self.robots]

    def close(self) -> None:
        for robot in self.robots:
            try:
                robot.close()
            except Exception as error:  # one robot's failure to close must not keep the others open
                print(f"fleet: closing {robot.name}: {type(error).__name__}: {error}", file=sys.stderr, flush=True)

    def __enter__(self) -> Fleet:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _drop(self, robot: FleetMember, reason: str) -> None:
        self.tallies[robot.name].dropped = reason
        print(f"fleet: {robot.name} left the fleet: {reason}", file=sys.stderr, flush=True)

    def _on_every_robot(self, work: Callable[[FleetMember], None], what: str, progress: bool) -> None:
        """``work`` on every active robot side by side; a robot that is lost is dropped."""
        failures: list[BaseException] = []

        def one(robot: FleetMember) -> None:
            started = time.perf_counter()
            try:
                work(robot)
            except RobotLost as lost:
                self._drop(robot, f"{what}: {lost}")
                return
            except BaseException as error:
                failures.append(error)
                return
            if progress:
                print(f"fleet: {robot.name}: {what} done in {time.perf_counter() - started:.1f} s",
                      file=sys.stderr, flush=True)

        threads = [threading.Thread(target=one, args=(r,), daemon=True) for r in self.active]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join()
        if failures:
            raise failures[0]
        if not self.active:
            raise FleetError("no robot is left: " + "; ".join(f"{t.name}: {t.dropped}" for t in self.tallies.values()))

    def evaluate(self, make_policy: PolicyFactory, task: Task, starts: Sequence[Cell] | None = None,
                 max_steps: int = 50, jsonl_path: str | Path | None = None,
                 progress: bool = True) -> list[TrajectoryResult]:
        """:func:`lfp_baxter.lfp.evaluation.evaluate.evaluate` over the fleet: one trajectory per start (default: all of
        ``task.starts``), each on whichever robot is free, the results (and the lines appended to
        ``jsonl_path``) in the order of the starts."""
        starts = task.starts if starts is None else tuple(starts)
        if jsonl_path is not None:
            Path(jsonl_path).parent.mkdir(parents=True, exist_ok=True)
        queue = deque(range(len(starts)))
        results: dict[int, TrajectoryResult] = {}
        state = {"running": 0, "failure": None}
        changed = threading.Condition()

        def next_start() -> int | None:
            """The next start to run; waits while a start may still come back from a faulting robot."""
            with changed:
                while not queue and state["running"] and state["failure"] is None:
                    changed.wait()
                if not queue or state["failure"] is not None:
                    return None
                state["running"] += 1
                return queue.popleft()

        def work(robot: FleetMember) -> None:
            try:
                robot.begin(make_policy, task)
            except RobotLost as lost:
                self._drop(robot, f"preparing {task.name}: {lost}")
                return
            except BaseException as error:
                with changed:
                    state["failure"] = state["failure"] or error
                    changed.notify_all()
                return
            while (index := next_start()) is not None:
                try:
                    result = robot.run(starts[index], max_steps)
                except RobotLost as lost:
                    with changed:
                        queue.appendleft(index)  # first in line for the robots that are left
                        state["running"] -= 1
                        changed.notify_all()
                    self._drop(robot, f"{task.name} from {starts[index]}: {lost}")
                    if progress:
                        print(f"fleet: the start {starts[index]} goes to the other robots", file=sys.stderr, flush=True)
                    return
                except BaseException as error:  # a bug, not a fault: the whole evaluation stops
                    with changed:
                        state["running"] -= 1
                        state["failure"] = state["failure"] or error
                        changed.notify_all()
                    return
                with changed:
                    results[index] = result
                    self.tallies[robot.name].starts += 1
                    log.add(index, result)
                    state["running"] -= 1
                    changed.notify_all()
                    if progress:
                        verdict = "success" if result.success else "failure"
                        print(f"[{len(results)}/{len(starts)}] {task.name} {result.mode} from {result.start}: "
                              f"{verdict} in {result.steps} steps (ground truth {result.ground_truth_length}) "
                              f"on {robot.name}", file=sys.stderr, flush=True)

        with open(jsonl_path, "a", encoding="utf-8") if jsonl_path is not None else nullcontext() as file:
            log = _OrderedLog(file)
            try:
                threads = [threading.Thread(target=work, args=(r,), name=f"fleet-{r.name}", daemon=True)
                           for r in self.active]
                for thread in threads:
                    thread.start()
                for thread in threads:
                    thread.join()
            finally:
                with changed:
                    log.close()
        if state["failure"] is not None:
            raise state["failure"]
        if queue:
            raise FleetError(f"no robot is left for {len(queue)} of {len(starts)} starts of {task.name}: "
                             + "; ".join(f"{t.name}: {t.dropped}" for t in self.tallies.values()))
        return [results[i] for i in range(len(starts))]


def robot_names(specs: Sequence[str]) -> list[str]:
    """A name per driver spec: the spec itself, numbered where several simulations share one
    (``sim#1``, ``sim#2``). A remote robot given twice is refused: it cannot run two starts at once."""
    if not specs:
        raise ValueError("a fleet needs at least one driver")
    names = []
    for spec in specs:
        count = specs.count(spec)
        if count > 1 and not isinstance(parse_driver_spec(spec), SimSpec):
            raise ValueError(f"driver {spec!r} is given {count} times; a robot can run only one start at a time")
        names.append(f"{spec}#{specs[:len(names) + 1].count(spec)}" if count > 1 else spec)
    return names
