"""One evaluation over several robots: the starts spread over a fleet, the results as one robot's.

A :class:`Fleet` holds one :class:`Robot` per driver spec and runs every start of an evaluation on
whichever robot is free (one queue, one thread per robot). The policy is deterministic given its
predictors, so a start gives the same trajectory on any of a set of identical robots: the results
come back in the order of the starts, and the JSON-lines log holds them in that order too, equal
line for line to one robot's but for the ``robot`` each line names. (The scores are as close as
one robot's own repeated passes: with real arm motion the puck comes to rest a hair's breadth
apart run to run, about 1e-5 of scores of 1e-3; the networks must run on as many torch threads,
``lfp evaluate --threads``, or the sums' order changes their last bits too.)

A robot that faults leaves the fleet: a trajectory that ended in a lost connection
(``core.errors.NotConnectedError``), or in a driver error the robot cannot ``recover()`` from, is not a result;
its start goes back to the front of the queue for the others, and the fleet's report names the
robot and why it left. A trajectory that failed for a task reason (the arm could not move the
puck, and the robot recovered) is a failure result, as in :func:`lfp.evaluate.evaluate`. The
evaluation ends in a :class:`FleetError` only when no robot is left for the starts still to run.

Two kinds of robot, each driven from a fleet thread:

* :class:`ProcessRobot`: a driver (by its spec) in a child process of its own, what
  :meth:`Fleet.open` makes of every spec. A simulation needs one: MuJoCo's OpenGL context belongs
  to the thread that made it. A remote robot needs one too: its client plans the arm's motion,
  removes the arm from the images and runs the policy, and two such clients in one interpreter
  starve each other's heartbeat (measured: the bridge's 0.3 s watchdog stopped a pick-and-place,
  frames went stale). It builds its own policy there, so the policy's recipe (``make_policy``)
  must be picklable (:class:`CheckpointPolicy` is).
* :class:`DriverRobot`: a driver object in this process (what the child runs, and what a caller
  with a connected driver may pass).
"""

from __future__ import annotations

import multiprocessing
import sys
import threading
import time
import traceback
from abc import ABC, abstractmethod
from collections import deque
from collections.abc import Callable, Sequence
from contextlib import nullcontext
from dataclasses import dataclass, replace
from pathlib import Path

from core.errors import DriverError
from core.grid import ACTIONS, Cell
from lfp.policy import Policy
from lfp.tasks import Task
from lfp.trajectory import TrajectoryResult, run_trajectory

#: What a robot builds its policy from, for one task: ``make_policy(driver, task)``. The driver
#: gives the robot's own camera (its view of the grid).
PolicyFactory = Callable[[object, Task], Policy]


class RobotLost(Exception):
    """The robot left the fleet; the message says why."""


class FleetError(RuntimeError):
    """The evaluation cannot go on: no robot is left, or a robot hit a bug (not a fault)."""


@dataclass(frozen=True)
class CheckpointPolicy:
    """The LfP policy from ``lfp train``'s checkpoints in ``models``, seen through the robot's own
    camera. Picklable, so a :class:`ProcessRobot` builds it in its own process."""

    models: Path
    mode: str
    metric: str
    device: str = "cpu"
    action_predictor: str = "four"  # or "conditional": one action-conditional network (lfp.action_conditional)
    horizon: int = 1  # 2: a two-action look-ahead (LfPPolicy)
    recovery: str | None = None  # lfp.recovery.RECOVERIES; None: Algorithm 1 as the paper has it
    # lfp.room.NORMALISATIONS; None: as the models' room.npz says (none where they have none)
    normalise: str | None = None

    def load(self, task: str):
        """The task's expert and the action predictors; a missing or bad checkpoint fails here."""
        from lfp.action_conditional import ACTION_PREDICTOR_KINDS, load_conditional
        from lfp.policy import ActionPredictors
        from lfp.prednet import load_checkpoint

        if self.action_predictor not in ACTION_PREDICTOR_KINDS:
            raise ValueError(f"unknown action predictor {self.action_predictor!r}; expected one of "
                             f"{', '.join(ACTION_PREDICTOR_KINDS)}")
        if self.action_predictor == "conditional":
            actions = load_conditional(Path(self.models), self.device)
        else:
            actions = ActionPredictors([load_checkpoint(Path(self.models) / f"{a.value}.safetensors",
                                                        map_location=self.device)[0] for a in ACTIONS])
        expert = load_checkpoint(Path(self.models) / f"{task}.safetensors", map_location=self.device)[0]
        return expert, actions

    def __call__(self, driver, task: Task) -> Policy:
        from lfp.policy import LfPPolicy
        from lfp.view import GridView

        expert, actions = self.load(task.name)
        view = GridView.from_camera(driver.describe()["camera"], actions.config.height, actions.config.width)
        return LfPPolicy(expert, actions, view, mode=self.mode, metric=self.metric, horizon=self.horizon,
                         recovery=self.recovery, room=room_normaliser(Path(self.models), driver, view, self.normalise))


def room_normaliser(models: Path, driver, view, method: str | None = None):
    """The map of ``driver``'s views into the light of the room the models learnt in
    (:mod:`lfp.room`), from the models' ``room.npz`` and the background the robot measured of its
    own room; None where nothing is to be done (``method`` "none", or None with models that have
    no room reference)."""
    from lfp.room import RoomError, RoomReference, check_normalisation

    reference = RoomReference.load(models)
    method = check_normalisation(method) if method is not None else (reference.method if reference else "none")
    if method == "none":
        return None
    if reference is None:
        raise RoomError(f"{models} has no room.npz (the training room's background): train the models "
                        f"again with lfp train, or evaluate with --normalise none")
    if (reference.background.shape[1], reference.background.shape[2]) != (view.height, view.width):
        raise RoomError(f"{models}/room.npz is for {reference.background.shape[1]}x{reference.background.shape[2]} "
                        f"views, the models take {view.height}x{view.width}")
    return reference.normaliser(view(driver.background()), method)


# --------------------------------------------------------------------------------------------
# Robots


class Robot(ABC):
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


class DriverRobot(Robot):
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
            if result.connection_lost:
                raise RobotLost(result.error)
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


class ProcessRobot(Robot):
    """A driver (by its spec, :func:`drivers.registry.open_driver`) in a child process of its own.

    The child runs a :class:`DriverRobot`; what it answers comes back through a pipe. A child that
    dies (or whose robot faults) is a lost robot; an exception there that is not a driver fault
    (a bug, a bad checkpoint) is a :class:`FleetError` here, with the child's traceback."""

    def __init__(self, name: str, spec: str, calibration_dir: Path | None = None, threads: int = 1) -> None:
        self.name, self.spec = name, spec
        context = multiprocessing.get_context("spawn")  # no fork: torch's and Zenoh's threads do not survive one
        self._conn, child = context.Pipe()
        self._process = context.Process(target=_serve_robot, name=f"lfp-robot-{name}", daemon=True,
                                        args=(child, name, spec, calibration_dir, threads))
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
        if kind == "lost":
            raise RobotLost(payload)
        if kind == "error":
            raise FleetError(f"robot {self.name}: {payload}")
        return payload


def _serve_robot(conn, name: str, spec: str, calibration_dir: Path | None, threads: int) -> None:
    """The child process of a :class:`ProcessRobot`: answer its requests until told to close."""
    import torch

    from drivers.registry import open_driver  # the backend is imported here, in the child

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
            try:
                handler = {"connect": robot.connect, "begin": robot.begin, "run": robot.run}[request]
                conn.send(("done", handler(*arguments)))
            except RobotLost as lost:
                conn.send(("lost", str(lost)))
            except Exception:
                conn.send(("error", traceback.format_exc(limit=8)))
    finally:
        robot.close()


# --------------------------------------------------------------------------------------------
# The fleet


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

    def __init__(self, robots: Sequence[Robot]) -> None:
        names = [r.name for r in robots]
        if not robots or len(set(names)) != len(names):
            raise ValueError(f"a fleet needs at least one robot and unique names, got {names}")
        self.robots = list(robots)
        self.tallies = {r.name: RobotTally(r.name) for r in robots}

    @classmethod
    def open(cls, specs: Sequence[str], calibration_dir: Path | None = None, threads: int = 1,
             progress: bool = True) -> Fleet:
        """A fleet of one robot per driver spec, each in a process of its own (``threads`` torch
        threads there), connected side by side. A robot that cannot connect is left out (the
        report says why); none at all is a :class:`FleetError`."""
        from drivers.registry import open_driver

        names = robot_names(specs)
        for spec in specs:  # a bad spec fails now, before any process starts
            open_driver(spec, calibration_dir)
        robots = [ProcessRobot(name, spec, calibration_dir, threads) for name, spec in zip(names, specs)]
        fleet = cls(robots)
        if progress:
            print(f"fleet: connecting {len(robots)} robots: {', '.join(names)}", file=sys.stderr, flush=True)
        try:
            fleet._on_every_robot(lambda robot: robot.connect(), "connect", progress)
        except BaseException:
            fleet.close()
            raise
        return fleet

    @property
    def active(self) -> list[Robot]:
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

    def _drop(self, robot: Robot, reason: str) -> None:
        self.tallies[robot.name].dropped = reason
        print(f"fleet: {robot.name} left the fleet: {reason}", file=sys.stderr, flush=True)

    def _on_every_robot(self, work: Callable[[Robot], None], what: str, progress: bool) -> None:
        """``work`` on every active robot side by side; a robot that is lost is dropped."""
        failures: list[BaseException] = []

        def one(robot: Robot) -> None:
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
        """:func:`lfp.evaluate.evaluate` over the fleet: one trajectory per start (default: all of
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

        def work(robot: Robot) -> None:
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
        if count > 1 and not spec.startswith("sim"):
            raise ValueError(f"driver {spec!r} is given {count} times; a robot can run only one start at a time")
        names.append(f"{spec}#{specs[:len(names) + 1].count(spec)}" if count > 1 else spec)
    return names
