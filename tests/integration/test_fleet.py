"""One evaluation over a fleet of robots (lfp/runtime/fleet.py): two ``lfp bridge`` sims on loopback,
each its own process behind a real Zenoh session, driven by the committed predictors. The
results must be one robot's, start for start, whichever robot ran each start, also when one
bridge is killed mid-run, killed in the middle of a pick-and-place, hangs with its liveliness
token up, or serves stale frames (real bridges over the real simulation, made faulty)."""

import json
import multiprocessing
import os
import re
import signal
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from lfp_baxter.core.errors import BridgeLostError, DriverTimeoutError, MotionError, NotConnectedError, StaleFrameError
from lfp_baxter.core.grid import Action
from lfp_baxter.drivers.registry import open_driver
from lfp_baxter.drivers.zenoh_remote.wire import messages
from lfp_baxter.drivers.zenoh_remote.bridge.replies import failed
from lfp_baxter.drivers.zenoh_remote.bridge.server import Bridge
from lfp_baxter.drivers.zenoh_remote.bridge.process import free_port, start_bridge, stop_bridge
from lfp_baxter.lfp.app.cli import main
from lfp_baxter.lfp.evaluation.evaluate import evaluate
from lfp_baxter.lfp.runtime.fleet import (CheckpointPolicy, DriverRobot, Fleet, FleetError, FleetMember, ProcessRobot,
                                          RobotLost, robot_names)
from lfp_baxter.lfp.policy.config import PolicyConfig
from lfp_baxter.core.grid import Cell
from lfp_baxter.lfp.policy.action_selection import Decision
from lfp_baxter.lfp.tasks.catalogue import get_task
from lfp_baxter.lfp.evaluation.trajectory import TrajectoryResult

MODELS = Path(__file__).resolve().parents[2] / "docs" / "results" / "models"
TASK = get_task("movetopos")
SAMPLE, MAX_STEPS = 3, 2  # lfp evaluate --sample 3: four starts spread over the grid
STARTS = TASK.starts[:: len(TASK.starts) // SAMPLE]
POLICY = CheckpointPolicy(MODELS, "sequence", PolicyConfig(recovery="none"))


def _assert_same(lines: list[dict], reference: list[dict]) -> None:
    """Start for start, the same trajectory and verdict in every field; the scores as close as one
    robot's own repeated passes come (the arm's physics put the puck down a hair's breadth apart
    run to run: measured up to 1e-5, against scores of about 1e-3 that differ by as much)."""
    def fields(line):
        return {k: v for k, v in line.items() if k not in ("robot", "scores")}

    assert [fields(line) for line in lines] == [fields(line) for line in reference]
    for line, expected in zip(lines, reference):
        for step, expected_step in zip(line["scores"], expected["scores"], strict=True):
            for metric, scores in expected_step.items():
                assert step[metric] == pytest.approx(scores, abs=5e-5), (line["start"], metric)


@pytest.fixture(scope="module")
def bridges():
    """Two sim bridges, started side by side (each takes seconds to come up)."""
    wanted = [(free_port(), "fleet-a"), (free_port(), "fleet-b")]
    with ThreadPoolExecutor(2) as pool:
        procs = list(pool.map(lambda port_id: start_bridge(*port_id, "--realtime-factor", "0"), wanted))
    yield [(f"zenoh://127.0.0.1:{port}/{robot_id}", proc) for (port, robot_id), proc in zip(wanted, procs)]
    for proc in procs:
        stop_bridge(proc)


@pytest.fixture(scope="module")
def reference(bridges, tmp_path_factory):
    """Today's evaluation on the first robot alone, on one torch thread as the fleet's robots run
    (another count sums the convolutions in another order: the scores' last bits differ). Its
    camera calibration is kept for the fleets (``--calibration``: the robots connect faster)."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    calibration = tmp_path_factory.mktemp("fleet") / "calibration"
    try:
        with open_driver(bridges[0][0]) as driver:
            results = evaluate(driver, POLICY(driver, TASK), TASK, STARTS, MAX_STEPS, progress=False)
            driver.calibration.save(calibration)
    finally:
        torch.set_num_threads(threads)
    assert any(r.steps > 0 for r in results) and all(r.error is None for r in results), [r.error for r in results]
    return [r.to_dict() for r in results], calibration


def test_two_robots_give_one_robots_results_start_for_start(bridges, reference, tmp_path):
    (a, _), (b, _) = bridges
    one_robot, calibration = reference
    out = tmp_path / "eval"
    assert main(["evaluate", "--models", str(MODELS), "--out", str(out), "--task", "movetopos", "--mode", "sequence",
                 "--driver", a, "--driver", b, "--calibration", str(calibration), "--sample", str(SAMPLE),
                 "--max-steps", str(MAX_STEPS), "--threads", "1", "--no-progress"]) == 0
    lines = [json.loads(line) for line in (out / "trajectories-movetopos-sequence.jsonl").read_text().splitlines()]
    _assert_same(lines, one_robot)  # in the starts' order
    ran = {name: sum(line["robot"] == name for line in lines) for name in (a, b)}
    assert all(count > 0 for count in ran.values()), ran  # the starts were spread over both
    summary = json.loads((out / "summary.json").read_text())
    assert summary["robots"] == [{"name": a, "starts": ran[a], "dropped": None},
                                 {"name": b, "starts": ran[b], "dropped": None}]
    assert summary["tasks"]["movetopos"]["sequence"]["trajectories"] == len(STARTS)


class _KillsItsBridge:
    """The real policy, which kills its robot's bridge as its second trajectory begins (the puck
    just placed): the bridge dies in the middle of the run, a trajectory under way."""

    def __init__(self, policy, bridge_pid):
        self.policy, self.bridge_pid, self.trajectories = policy, bridge_pid, 0
        self.mode, self.metric = policy.mode, policy.metric

    def reset(self):
        self.trajectories += 1
        if self.trajectories == 2:
            os.kill(self.bridge_pid, signal.SIGKILL)
        self.policy.reset()

    def decide(self, image, puck_cell=None):
        return self.policy.decide(image, puck_cell)


@dataclass(frozen=True)
class _KillTheBridgeOf:
    """The policy recipe the robots build in their processes: robot ``robot_id``'s kills its bridge."""

    robot_id: str
    bridge_pid: int

    def __call__(self, driver, task):
        policy = POLICY(driver, task)
        return _KillsItsBridge(policy, self.bridge_pid) if driver.config.link.robot_id == self.robot_id else policy


def test_a_robot_whose_bridge_dies_hands_its_start_to_the_other(bridges, reference, tmp_path):
    # Last of the bridge tests: it kills the second bridge.
    (a, _), (b, doomed) = bridges
    one_robot, calibration = reference
    log = tmp_path / "trajectories.jsonl"
    with Fleet.open([a, b], calibration, progress=False, open_driver=open_driver) as fleet:
        results = fleet.evaluate(_KillTheBridgeOf("fleet-b", doomed.pid), TASK, STARTS, MAX_STEPS, log, progress=False)
        report = {robot["name"]: robot for robot in fleet.report()}
    assert doomed.poll() is not None  # it did die
    _assert_same([r.to_dict() for r in results], one_robot)
    assert report[b]["starts"] == 1, report  # its first start; the second was under way when it died
    assert report[b]["dropped"] is not None and "movetopos from" in report[b]["dropped"], report
    assert report[a] == {"name": a, "starts": len(STARTS) - 1, "dropped": None}
    assert [r.robot for r in results].count(b) == 1
    lines = [json.loads(line) for line in log.read_text().splitlines()]
    _assert_same(lines, one_robot)  # the log too, in the starts' order


# -- robot faults: real bridges over the real simulation, made faulty ---------------------------


class _FaultyBridge(Bridge):
    """The real bridge over the real simulated Baxter, which turns faulty as the first
    pick-and-place after :meth:`arm` is handed to it (the trigger is the bridge's own: nothing
    races the client), its liveliness token standing throughout unless it is killed. Built on the
    bridge's public extension points only (``answer``, ``publish``, ``execute``):

    * ``hang``: it answers no query from then on (each waits, unanswered, until :meth:`heal`,
      and is then refused); the pick-and-place under way finishes, joint states keep coming;
    * ``freeze``: it hangs whole: the pick-and-place is accepted but never ends, nothing is
      published, no query is answered;
    * ``old-frames``: its camera gives the frame it gave last before, with that frame's stamp;
    * ``restamped``: that old frame, stamped with the robot's clock now;
    * ``killed``: its process is killed (SIGKILL) a third of the way into the motion, which
      takes wall time (the sim at 3 x real time).

    What happened is written to the marker (JSON) as it turns faulty. :meth:`heal` makes it
    a working bridge again, for the next fault."""

    def __init__(self, hardware, **options):
        super().__init__(hardware, **options)
        self.fault, self.marker = None, None
        self.faulty = threading.Event()
        self.healed = threading.Event()  # what the unanswered queries wait for
        self.last_frame = None

    def arm(self, fault: str, marker: str) -> None:
        self.heal()
        self.fault, self.marker = fault, Path(marker)
        self.hardware.realtime_factor = 3.0 if fault == "killed" else 0.0

    def heal(self) -> None:
        self.fault, self.last_frame = None, None
        self.faulty.clear()
        self.healed.set()  # the queries held so far are refused (their clients are gone)
        self.healed = threading.Event()

    def _turn_faulty(self, command, duration: float) -> None:
        self.marker.write_text(json.dumps({"fault": self.fault, "pick_place": command.id, "duration": duration}))
        self.faulty.set()

    def _kill_into(self, command, started: float, duration: float) -> None:
        ends = np.cumsum([segment.duration for segment in command.segments])
        while self.hardware.clock() - started < duration / 3:
            time.sleep(0.005)
        into = self.hardware.clock() - started
        self.marker.write_text(json.dumps({"fault": "killed", "pick_place": command.id, "duration": duration,
                                           "segment": int(np.searchsorted(ends, into)) + 1, "into": into}))
        os.kill(os.getpid(), signal.SIGKILL)

    def execute(self, kind: str, command) -> bool:
        if not (self.fault is not None and kind == "pick_place" and not self.faulty.is_set()):
            return super().execute(kind, command)
        duration = sum(segment.duration for segment in command.segments)
        started = self.hardware.clock()
        self._turn_faulty(command, duration)  # before anything moves
        if self.fault == "freeze":
            return True  # accepted, and it never ends: no result
        begun = super().execute(kind, command)
        if self.fault == "killed":  # once it is under way
            threading.Thread(target=self._kill_into, args=(command, started, duration), daemon=True).start()
        return begun

    def publish(self, key: str, payload: bytes) -> None:
        if not (self.fault == "freeze" and self.faulty.is_set()):
            super().publish(key, payload)

    def answer(self, key: str, payload: bytes) -> bytes:
        if self.fault in ("hang", "freeze") and self.faulty.is_set():
            healed = self.healed
            healed.wait()  # unanswered while the fault lasts
            return failed("the query was held by a hung bridge")
        if key != self.keys.camera or self.fault not in ("old-frames", "restamped"):
            return super().answer(key, payload)
        if self.faulty.is_set() and self.last_frame is not None:
            old = self.last_frame
            return messages.encode_frame(old.image, old.stamp if self.fault == "old-frames" else self.hardware.clock())
        reply = super().answer(key, payload)
        self.last_frame = messages.decode_frame_answer(reply)  # the frame it gave, kept for later
        return reply


def _serve_faulty_bridge(port: int, robot_id: str, control) -> None:
    """A child process: the sim bridge ``lfp bridge`` serves, made faulty; ``control`` (a pipe)
    says which fault is next: ("arm", fault, marker) or ("heal",), each answered "ready"."""
    from lfp_baxter.drivers.zenoh_remote.bridge.serve_sim import sim_bridge

    bridge = _FaultyBridge(sim_bridge(robot_id, port).hardware, robot_id=robot_id, port=port)

    def listen() -> None:
        while True:
            request, *arguments = control.recv()
            getattr(bridge, request)(*arguments)
            control.send("ready")

    try:
        bridge.start()
        threading.Thread(target=listen, daemon=True).start()
        control.send("ready")
        bridge.serve_forever()
    finally:
        bridge.hardware.close()


class _FaultyBridgeProcess:
    """A :class:`_FaultyBridge` in a process of its own, started again where it was killed."""

    def __init__(self) -> None:
        self.proc = None

    def arm(self, fault: str, marker: Path) -> str:
        """Its spec once it is armed with ``fault``."""
        if self.proc is None or not self.proc.is_alive():
            self.stop()
            context = multiprocessing.get_context("spawn")
            self.port, (self.control, child) = free_port(), context.Pipe()
            self.proc = context.Process(target=_serve_faulty_bridge, args=(self.port, "faulty", child), daemon=True)
            self.proc.start()
            self._wait(f"the faulty bridge did not start (exit code {self.proc.exitcode})")
        self.control.send(("arm", fault, str(marker)))
        self._wait(f"the faulty bridge was not armed with {fault}")
        return f"zenoh://127.0.0.1:{self.port}/faulty"

    def _wait(self, problem: str) -> None:
        assert self.control.poll(120) and self.control.recv() == "ready", problem

    def stop(self) -> None:
        if self.proc is not None:
            self.proc.kill()
            self.proc.join(10)
            self.control.close()


FAULTS = ("hang", "freeze", "old-frames", "restamped", "killed")
FAULT_START = STARTS[0]  # its first action is a pick-and-place


class _FirstRobot(FleetMember):
    """The first bridge's robot in a process of its own, which begins only once ``doomed`` runs a
    trajectory (so the faulty robot takes the start first). The process is connected once and
    shared by the fleets below (``shared``); a fault of its own (a starved machine) closes it, so
    that the next fleet gets a fresh one instead of failing too."""

    name = "first"

    def __init__(self, shared: dict, spec: str, calibration: Path, doomed: "_Eager"):
        self.shared, self.spec, self.calibration, self.doomed = shared, spec, calibration, doomed

    def connect(self):
        if self.shared.get("robot") is None:
            robot = ProcessRobot(self.name, self.spec, open_driver, self.calibration)
            robot.connect()
            self.shared["robot"] = robot

    def begin(self, make_policy, task):
        assert self.doomed.running.wait(120), f"{self.doomed.name} never began"
        self._lost_or(self.shared["robot"].begin, make_policy, task)

    def run(self, start, max_steps):
        return self._lost_or(self.shared["robot"].run, start, max_steps)

    def _lost_or(self, call, *arguments):
        try:
            return call(*arguments)
        except RobotLost:
            self.shared.pop("robot").close()
            raise

    def close(self):
        pass  # the fixture's


@pytest.fixture(scope="module")
def first_robot(bridges, reference):
    """Where the faults' fleets keep their first robot (see :class:`_FirstRobot`)."""
    shared = {}
    yield shared
    if shared.get("robot") is not None:
        shared["robot"].close()


class _Eager(DriverRobot):
    """A driver in this process that says when it begins its first trajectory."""

    def __init__(self, name, driver):
        super().__init__(name, driver)
        self.running = threading.Event()

    def run(self, start, max_steps):
        self.running.set()
        return super().run(start, max_steps)


@pytest.fixture(scope="module")
def faulty_bridge():
    bridge = _FaultyBridgeProcess()
    yield bridge
    bridge.stop()


@pytest.mark.parametrize("fault", FAULTS)  # killed last: the others share one bridge process
def test_a_robot_fault_mid_trajectory_hands_the_start_to_the_other_robot(bridges, reference, first_robot,
                                                                       faulty_bridge, fault, tmp_path):
    """A bridge that hangs (its token up), freezes, serves stale or re-stamped frames, or dies in
    the middle of its first pick-and-place: its start is no failure of the policy but runs again,
    from scratch, on the other robot; the result is one robot's, the report says why it left."""
    one_robot, calibration = reference
    marker = tmp_path / "fault.json"
    doomed = _Eager(f"faulty-{fault}", open_driver(faulty_bridge.arm(fault, marker), calibration))
    fleet = Fleet([doomed, _FirstRobot(first_robot, bridges[0][0], calibration, doomed)])
    try:
        fleet.robots[1].connect()
        doomed.connect()
        results = fleet.evaluate(POLICY, TASK, [FAULT_START], MAX_STEPS, progress=False)
    finally:
        doomed.close()
    happened = json.loads(marker.read_text())  # it turned faulty in a pick-and-place
    assert happened["fault"] == fault and happened["duration"] > 0, happened
    _assert_same([r.to_dict() for r in results], [one_robot[STARTS.index(FAULT_START)]])  # run again on the first
    report = {robot["name"]: robot for robot in fleet.report()}
    assert report["first"] == {"name": "first", "starts": 1, "dropped": None}, report
    assert report[doomed.name]["starts"] == 0 and report[doomed.name]["dropped"] is not None, report
    assert re.fullmatch(rf"{TASK.name} from {re.escape(str(FAULT_START))}: {WHY[fault]}.*",
                        report[doomed.name]["dropped"]), report[doomed.name]
    proc = faulty_bridge.proc
    if fault == "killed":  # by SIGKILL, in the middle of the motion
        proc.join(10)
        assert proc.exitcode == -signal.SIGKILL, proc.exitcode
        assert 0 < happened["into"] < happened["duration"], happened
    else:
        assert proc.is_alive()  # its token stood to the end: a hang, not a death


# How each fault reads in the fleet's report: a robot fault, the error's class and what it says.
WHY = {
    "hang": r"robot fault: DriverTimeoutError: \S+: no reply from the bridge within 1 s",
    "freeze": r"robot fault: StaleFrameError: no joint state from the bridge in the last 0.5 s while it executed "
              r"pick_place \S+, its liveliness token still up \(a bridge that hangs\)",
    "old-frames": r"robot fault: StaleFrameError: the camera frame is \d+\.\d+ s old \(at most 0.5 s allowed\)",
    "restamped": r"robot fault: StaleFrameError: the camera frame stamped \d+\.\d+ s is the image already given at "
                 r"\d+\.\d+ s, when the arm stood \d\.\d+ rad \(its farthest joint\) from where it stands now: "
                 r"the bridge serves an old image re-stamped",
    # killed: its token goes with its process, noticed within about a second; where its states
    # stopping is noticed first (0.5 s), the client says so, the token not yet seen gone
    "killed": r"robot fault: (BridgeLostError: the bridge for robot '\S+' went away \(liveliness token \S+ withdrawn\) "
              r"before the result of \S+|StaleFrameError: no joint state from the bridge in the last 0.5 s while "
              r"it executed pick_place \S+, its liveliness token still up)",
}


# -- the fleet's rules, with robots that are test doubles --------------------------------------


def _result(start: Cell, robot: str) -> TrajectoryResult:
    return TrajectoryResult(task=TASK.name, mode="sequence", metric="mse", start=start, visited=[start], actions=[],
                            scores=[], success=False, steps=0, ground_truth_length=len(TASK.expert_path(start)) - 1,
                            deviated=True, extra_steps=None, first_action_correct=False, robot=robot)


class _Scripted(FleetMember):
    """Answers each start at once, until ``fails_after`` starts; then fails as told."""

    def __init__(self, name, fails_after, failure):
        self.name, self.fails_after, self.failure, self.ran = name, fails_after, failure, 0

    def connect(self):
        pass

    def begin(self, make_policy, task):
        pass

    def run(self, start, max_steps):
        if self.ran >= self.fails_after:
            raise self.failure
        self.ran += 1
        return _result(start, self.name)

    def close(self):
        pass


def test_the_run_fails_only_when_no_robot_is_left_and_keeps_its_lines(tmp_path):
    log = tmp_path / "t.jsonl"
    fleet = Fleet([_Scripted("x", 1, RobotLost("arm fault")), _Scripted("y", 2, RobotLost("bridge gone"))])
    left = len(STARTS) - 3  # x ran one start, y two
    with pytest.raises(FleetError, match=rf"no robot is left for {left} of {len(STARTS)} starts.*x: .*arm fault.*y: .*bridge gone"):
        fleet.evaluate(None, TASK, STARTS, 1, log, progress=False)
    lines = [TrajectoryResult.from_dict(json.loads(line)) for line in log.read_text().splitlines()]
    assert sorted(line.start for line in lines) == sorted(STARTS[:3])  # the three that finished, kept


class _FailingArm:
    """A driver double (no transport below it) whose every action fails with ``failure``;
    ``recover()`` fails with ``recovery`` if one is given."""

    def __init__(self, failure, recovery=None):
        self.failure, self.recovery, self.recovered = failure, recovery, 0

    def reset_puck(self, cell):
        pass

    def observe(self):
        return SimpleNamespace(image=None)  # what the policy double looks at: nothing

    def perform(self, action):
        raise self.failure

    def recover(self):
        self.recovered += 1
        if self.recovery is not None:
            raise self.recovery


class _GoesRight:
    mode, metric = "sequence", "mse"

    def reset(self):
        pass

    def decide(self, image, puck_cell=None):
        return Decision(Action.RIGHT, {"mse": {}}, "mse", None, None, None)


@pytest.mark.parametrize("failure, recovery, lost", [
    (MotionError("the arm did not follow its trajectory"), None, None),  # a task failure: a result
    (MotionError("the arm did not follow its trajectory"), NotConnectedError("no bridge"), "then it could not recover"),
    (DriverTimeoutError("no reply from the bridge within 1 s"), None, "robot fault: DriverTimeoutError: no reply"),
    (StaleFrameError("the camera frame is 2.0 s old"), None, "robot fault: StaleFrameError: the camera frame"),
    (BridgeLostError("the bridge is gone"), None, "robot fault: BridgeLostError: the bridge is gone"),
])
def test_a_robot_fault_is_no_result_but_a_task_failure_is(failure, recovery, lost):
    arm = _FailingArm(failure, recovery)
    robot = DriverRobot("r", arm)
    robot.begin(lambda driver, task: _GoesRight(), TASK)
    if lost is None:
        result = robot.run(STARTS[0], MAX_STEPS)  # the robot recovered: the policy failed the task
        assert (result.success, result.robot, result.error) == (False, "r", f"MotionError: {failure}")
        assert arm.recovered == 1
    else:
        with pytest.raises(RobotLost, match=re.escape(lost)):
            robot.run(STARTS[0], MAX_STEPS)
        assert arm.recovered == (recovery is not None)  # a robot fault is not recovered from: it leaves


def test_a_bug_in_a_robot_stops_the_run_instead_of_moving_its_starts():
    fleet = Fleet([_Scripted("x", 0, ZeroDivisionError("a bug")), _Scripted("y", 99, None)])
    with pytest.raises(ZeroDivisionError):
        fleet.evaluate(None, TASK, STARTS, 1, progress=False)
    assert fleet.report()[0]["dropped"] is None  # a bug is not a robot fault


def test_robot_names_and_refusals(tmp_path, capsys):
    assert robot_names(["sim", "sim", "zenoh://h:1/a"]) == ["sim#1", "sim#2", "zenoh://h:1/a"]
    with pytest.raises(ValueError, match="given 2 times"):
        robot_names(["zenoh://h:1/a", "zenoh://h:1/a"])
    args = ["evaluate", "--models", str(MODELS), "--out", str(tmp_path / "e"), "--driver", "sim", "--driver", "sim",
            "--record", str(tmp_path / "r.rrd")]
    assert main(args) == 2
    assert "--record follows one robot" in capsys.readouterr().err


def test_reproduce_runs_each_evaluation_over_the_whole_fleet_one_at_a_time(tmp_path):
    from lfp_baxter.lfp.app.reproduce import QUICK, evaluate_jobs, evaluation_dir, fleet_report

    a, b = "zenoh://127.0.0.1:7447/baxter-a", "zenoh://127.0.0.1:7448/baxter-b"
    assert QUICK.with_drivers(["sim+kinematic"]).driver == "sim+kinematic"  # one: every stage
    assert QUICK.with_drivers(["sim+kinematic"]).evaluation_robots == ("sim+kinematic",)
    config = QUICK.with_drivers([a, b])
    assert config.driver == "sim" and config.evaluation_robots == (a, b)  # the sim's human still collects
    jobs = evaluate_jobs(tmp_path / "models", tmp_path, config, None)
    for previous, job in zip([None, *jobs], jobs):
        assert [job.command[k + 1] for k, part in enumerate(job.command) if part == "--driver"] == [a, b]
        assert (previous is None) or previous.label in job.needs  # the robots serve one evaluation at a time
    single = evaluate_jobs(tmp_path / "models", tmp_path, QUICK, None)
    assert not any(other.label in job.needs for job in single for other in single)  # one robot each: side by side
    # The report adds up what every evaluation's fleet said.
    for folder, robots in (("movetopos-sequence", [{"name": a, "starts": 2, "dropped": None},
                                                   {"name": b, "starts": 1, "dropped": "BridgeLostError: gone"}]),
                           ("pushpull-single", [{"name": a, "starts": 1, "dropped": None},
                                                {"name": b, "starts": 2, "dropped": None}])):
        path = evaluation_dir(tmp_path, config.metric) / folder / "summary.json"
        path.parent.mkdir(parents=True)
        path.write_text(json.dumps({"metric": config.metric, "tasks": {}, "robots": robots}))
    assert fleet_report(tmp_path, config) == [
        {"name": a, "starts": 3, "dropped": []},
        {"name": b, "starts": 3, "dropped": [f"evaluate movetopos-sequence ({config.metric}): BridgeLostError: gone"]}]
    assert fleet_report(tmp_path, QUICK) is None
