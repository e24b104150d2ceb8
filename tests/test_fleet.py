"""One evaluation over a fleet of robots (lfp/fleet.py): two ``lfp bridge`` sims on loopback,
each its own process behind a real Zenoh session, driven by the committed predictors. The
results must be one robot's, start for start, whichever robot ran each start, also when one
bridge is killed mid-run."""

import json
import os
import signal
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import pytest
import torch

from drivers.registry import open_driver
from drivers.zenoh_remote.process import free_port, start_bridge, stop_bridge
from lfp.cli import main
from lfp.evaluate import evaluate
from lfp.fleet import CheckpointPolicy, Fleet, FleetError, Robot, RobotLost, robot_names
from core.grid import Cell
from lfp.tasks import get_task
from lfp.trajectory import TrajectoryResult

MODELS = Path(__file__).resolve().parents[1] / "docs" / "results" / "models"
TASK = get_task("movetopos")
SAMPLE, MAX_STEPS = 3, 2  # lfp evaluate --sample 3: four starts spread over the grid
STARTS = TASK.starts[:: len(TASK.starts) // SAMPLE]
POLICY = CheckpointPolicy(MODELS, "sequence", "mse-minus-change")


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
    with Fleet.open([a, b], calibration, progress=False) as fleet:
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


# -- the fleet's rules, with robots that are test doubles --------------------------------------


def _result(start: Cell, robot: str) -> TrajectoryResult:
    return TrajectoryResult(task=TASK.name, mode="sequence", metric="mse", start=start, visited=[start], actions=[],
                            scores=[], success=False, steps=0, ground_truth_length=len(TASK.expert_path(start)) - 1,
                            deviated=True, extra_steps=None, first_action_correct=False, robot=robot)


class _Scripted(Robot):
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
    from lfp.reproduce import QUICK, evaluate_jobs, evaluation_dir, fleet_report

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
