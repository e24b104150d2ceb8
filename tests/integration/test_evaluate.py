"""Scoring trajectories: run_trajectory and evaluate through the kinematic sim, and summarise."""

import json

import numpy as np
import pytest
import torch

from lfp_baxter.drivers.mujoco_sim import MujocoSimDriver, SimConfig
from lfp_baxter.core.errors import DriverError, RoomChangedError, StaleFrameError
from lfp_baxter.core.types import ActionOutcome
from lfp_baxter.lfp.evaluation.evaluate import MAX_HAND_BACKS, cell_mismatches, evaluate, summarise
from lfp_baxter.core.grid import ACTIONS, GRID, Action, Cell
from lfp_baxter.lfp.policy.action_selection import METRICS, ActionPredictors, Decision, LfPPolicy
from lfp_baxter.lfp.evaluation.trajectory import TrajectoryResult
from lfp_baxter.lfp.prednet import PredNet, PredNetConfig
from lfp_baxter.lfp.tasks.catalogue import TASKS
from lfp_baxter.lfp.observation.grid_view import GridView

RESULT_FIELDS = {"task", "mode", "metric", "start", "visited", "actions", "scores", "success", "steps",
                 "ground_truth_length", "deviated", "extra_steps", "first_action_correct", "error"}
SIM_FIELDS = RESULT_FIELDS | {"true_cells", "checks"}  # the sim's truth beside what the camera saw; its checks


@pytest.fixture(autouse=True)
def one_thread():
    torch.set_num_threads(1)


@pytest.fixture(scope="module")
def sim():
    with MujocoSimDriver(SimConfig(motion="kinematic")) as driver:
        yield driver


def _decision(action: Action, metric: str) -> Decision:
    empty = np.zeros((0,), dtype=np.float32)
    scores = {metric: {a.value: (0.0 if a is action else 1.0) for a in ACTIONS}}
    return Decision(action=action, scores_by_metric=scores, metric=metric,
                    expert_prediction=empty, action_predictions=empty, state_view=empty)


class OraclePolicy:
    """Test double: the expert's action at the puck's true cell (sim ground truth)."""

    mode = "single"
    metric = "oracle"

    def __init__(self, driver: MujocoSimDriver, task):
        self.driver, self.task, self.resets = driver, task, 0

    def reset(self) -> None:
        self.resets += 1

    def decide(self, image: np.ndarray, puck_cell=None) -> Decision:
        assert image.dtype == np.uint8 and image.ndim == 3
        return _decision(self.task.expert_move(self.driver.true_puck_cell()[0]), self.metric)


class AlwaysUpPolicy:
    mode = "sequence"
    metric = "up"

    def reset(self) -> None:
        pass

    def decide(self, image: np.ndarray, puck_cell=None) -> Decision:
        return _decision(Action.UP, self.metric)


def test_the_oracle_succeeds_without_deviation_and_is_logged(sim, tmp_path):
    log = tmp_path / "runs" / "oracle.jsonl"
    results = []
    samples = {"movetopos": [Cell(0, 0), Cell(13, 8), Cell(14, 0), Cell(7, 4)],
               "pushpull": [Cell(13, 1), Cell(0, 5), Cell(6, 8), Cell(1, 0)]}
    for name, starts in samples.items():
        task = TASKS[name]
        oracle = OraclePolicy(sim, task)
        found = evaluate(sim, oracle, task, starts=starts, jsonl_path=log, progress=False)
        assert oracle.resets == len(starts)
        for start, result in zip(starts, found):
            assert result.start == start and result.success and not result.deviated
            assert result.visited == list(task.expert_path(start))
            assert result.steps == result.ground_truth_length == task.ground_truth_length(start)
            assert result.extra_steps is None and result.first_action_correct
        assert sim.true_puck_cell()[0] == found[-1].visited[-1]  # the sim agrees with the log
        results += found
    summary = summarise(results)
    for name in samples:
        figures = summary[name]["single"]
        assert figures["trajectories"] == 4
        assert figures["success_rate"] == 1.0 and figures["no_deviation_rate"] == 1.0
        assert figures["extra_steps"] is None
        assert figures["correct_single_image_action_rate"] == 1.0
        assert figures["first_state"] == {"success_correct": 1.0, "success_incorrect": 0.0,
                                          "failure_correct": None, "failure_incorrect": None}
    lines = log.read_text().splitlines()
    assert len(lines) == len(results)
    for line, result in zip(lines, results):
        data = json.loads(line)
        assert set(data) == SIM_FIELDS
        assert data["start"] == result.start.as_list() and data["steps"] == result.steps
        assert data["true_cells"] == data["visited"]  # the camera saw the puck where it really was
        assert TrajectoryResult.from_dict(data) == result
    assert cell_mismatches(results) == {
        "mismatches": 0, "compared": sum(len(r.visited) for r in results),
        "groups": {f"{name}/single": {"mismatches": 0, "compared": sum(len(r.visited) for r in results
                                                                       if r.task == name)} for name in samples}}


def test_always_up_fails_after_max_steps_counting_blocked_moves(sim):
    task = TASKS["movetopos"]
    for start in (Cell(0, 0), Cell(5, 7), Cell(13, 2)):
        result = evaluate(sim, AlwaysUpPolicy(), task, starts=[start], max_steps=12, progress=False)[0]
        assert not result.success and result.steps == 12 and len(result.visited) == 13
        assert result.actions == [Action.UP] * 12
        blocked = sum(a == b for a, b in zip(result.visited, result.visited[1:]))
        assert blocked == 12 - (GRID.rows - 1 - start.y)
        assert result.visited[-1] == Cell(start.x, GRID.rows - 1)
        assert result.deviated and result.extra_steps is None and not result.first_action_correct
    # Where "up" is the expert's action it reaches the goal and stops there.
    result = evaluate(sim, AlwaysUpPolicy(), task, starts=[Cell(14, 3)], max_steps=12, progress=False)[0]
    assert result.success and result.steps == 5 and not result.deviated and result.first_action_correct


def test_a_trajectory_whose_motion_fails_is_a_failure_with_its_reason_and_the_run_goes_on(tmp_path):
    # A sim that demands the puck land exactly on the cell centre: every real arm motion "misses".
    task = TASKS["movetopos"]
    starts = [Cell(12, 8), Cell(14, 6)]
    with MujocoSimDriver(SimConfig(placement_tolerance_m=1e-9)) as driver:
        results = evaluate(driver, OraclePolicy(driver, task), task, starts=starts, max_steps=5,
                           jsonl_path=tmp_path / "log.jsonl", progress=False)
        assert driver.state.value == "active"  # recovered after each failure
    assert [r.start for r in results] == starts
    for result in results:
        assert not result.success and result.steps == 0 and result.visited == [result.start]
        assert result.error.startswith("MotionError: ") and "not within 0 mm" in result.error
    logged = [json.loads(line) for line in (tmp_path / "log.jsonl").read_text().splitlines()]
    assert [line["error"] for line in logged] == [r.error for r in results]
    assert summarise(results)["movetopos"]["single"]["success_rate"] == 0.0


def test_the_real_policy_runs_through_the_sim(sim):
    torch.manual_seed(0)
    config = PredNetConfig(height=16, width=24, stack_sizes=(3, 4, 8), r_stack_sizes=(3, 4, 8))
    view = GridView.from_camera(sim.describe()["camera"], 16, 24)
    policy = LfPPolicy(PredNet(config), ActionPredictors([PredNet(config) for _ in ACTIONS]), view,
                       mode="sequence")
    result = evaluate(sim, policy, TASKS["pushpull"], starts=[Cell(5, 2)], max_steps=3, progress=False)[0]
    assert result.steps == len(result.actions) == len(result.scores) <= 3
    for cell, action, after in zip(result.visited, result.actions, result.visited[1:]):
        assert GRID.step(cell, action)[0] == after
    for step in result.scores:
        assert set(step) == set(METRICS)
        assert all(set(scores) == {a.value for a in ACTIONS} for scores in step.values())
    assert (result.mode, result.metric) == ("sequence", "mse-minus-change")


def _result(success: bool, deviated: bool, extra: int | None, first_correct: bool,
            mode: str = "single", task: str = "movetopos", metric: str = "mse") -> TrajectoryResult:
    return TrajectoryResult(task=task, mode=mode, metric=metric, start=Cell(0, 0), visited=[Cell(0, 0)],
                            actions=[], scores=[], success=success, steps=22 + (extra or 0),
                            ground_truth_length=22, deviated=deviated, extra_steps=extra,
                            first_action_correct=first_correct)


def test_summarise_matches_figures_computed_by_hand():
    results = [
        _result(True, False, None, True),
        _result(True, True, 2, False),
        _result(True, True, 5, True),
        _result(True, True, 1, True),
        _result(False, True, None, False),
        _result(False, True, None, False, mode="sequence"),
        _result(True, True, 1, True, mode="sequence"),
        _result(True, True, 2, True, mode="sequence"),
        _result(True, False, None, False, task="pushpull"),
        _result(True, False, None, True, task="pushpull"),
    ]
    summary = summarise(results)
    assert summary["movetopos"]["single"] == {
        "trajectories": 5, "success_rate": 0.8, "no_deviation_rate": 0.25,
        "extra_steps": {"median": 2, "max": 5, "min": 1},
        "correct_single_image_action_rate": 0.6,
        "first_state": {"success_correct": 0.75, "success_incorrect": 0.25,
                        "failure_correct": 0.0, "failure_incorrect": 1.0},
    }
    assert summary["movetopos"]["sequence"] == {
        "trajectories": 3, "success_rate": pytest.approx(2 / 3), "no_deviation_rate": 0.0,
        "extra_steps": {"median": 1.5, "max": 2, "min": 1},
    }
    assert summary["pushpull"]["single"] == {
        "trajectories": 2, "success_rate": 1.0, "no_deviation_rate": 1.0, "extra_steps": None,
        "correct_single_image_action_rate": 0.5,
        "first_state": {"success_correct": 0.5, "success_incorrect": 0.5,
                        "failure_correct": None, "failure_incorrect": None},
    }
    failures_only = summarise([_result(False, True, None, True)])["movetopos"]["single"]
    assert failures_only["no_deviation_rate"] is None and failures_only["extra_steps"] is None
    assert failures_only["first_state"]["success_correct"] is None
    assert failures_only["first_state"]["failure_correct"] == 1.0


def test_summarise_refuses_mixed_metrics():
    with pytest.raises(ValueError, match="metrics"):
        summarise([_result(True, False, None, True), _result(True, False, None, True, metric="mse-minus-change")])


class GridDriver:
    """Test double of a backend with no truth: the puck moves on the grid as asked."""

    def reset_puck(self, cell: Cell) -> None:
        self.cell = cell

    def observe(self):
        from types import SimpleNamespace

        return SimpleNamespace(image=np.zeros((4, 4, 3), np.uint8))

    def perform(self, action) -> ActionOutcome:
        start = self.cell
        self.cell, moved = GRID.step(start, Action.parse(action))
        return ActionOutcome(Action.parse(action), start, self.cell, moved, detail=self._truth())

    def _truth(self) -> dict:
        return {}


class WrongTruthDriver(GridDriver):
    """Test double of a sim whose truth differs from what the camera saw once (after step 2)."""

    def reset_puck(self, cell: Cell) -> None:
        super().reset_puck(cell)
        self.steps = 0

    def true_puck_cell(self):
        return self.cell, 0.0

    def _truth(self) -> dict:
        self.steps += 1
        true = Cell(self.cell.x - 1, self.cell.y) if self.steps == 2 else self.cell
        return {"true_cell": true.as_list()}


def test_the_true_cells_are_recorded_beside_the_seen_ones_and_never_scored():
    from lfp_baxter.lfp.app.reproduce import seen_against_true

    task, start = TASKS["movetopos"], Cell(14, 3)  # five steps up reach the goal
    result = evaluate(WrongTruthDriver(), AlwaysUpPolicy(), task, starts=[start], progress=False)[0]
    assert result.success and result.steps == 5  # success is what the camera saw
    assert result.true_cells[0] == start and result.true_cells[2] == Cell(13, 5) != result.visited[2]
    assert result.cell_mismatches == (1, 6)
    line = json.loads(result.to_json())
    assert line["true_cells"][2] == [13, 5] and TrajectoryResult.from_dict(line) == result
    assert cell_mismatches([result]) == {"mismatches": 1, "compared": 6,
                                         "groups": {"movetopos/sequence": {"mismatches": 1, "compared": 6}}}
    assert seen_against_true({"up": [result]})["mismatches"] == 1

    # A backend with no truth: nothing recorded, nothing compared; old lines load as they were.
    plain = evaluate(GridDriver(), AlwaysUpPolicy(), task, starts=[start], progress=False)[0]
    assert plain.true_cells is None and "true_cells" not in plain.to_dict()
    assert cell_mismatches([plain])["mismatches"] is None
    old = {k: v for k, v in line.items() if k != "true_cells"}
    assert TrajectoryResult.from_dict(old).true_cells is None


class DriftingDriver(GridDriver):
    """Test double of a backend whose room changes: each view says what the robot checked; the
    camera is knocked as the second trajectory begins, corrected once, and knocked again past
    what can be corrected during the third; the truth says when."""

    def __init__(self):
        self.trajectory, self.views, self.fault = 0, 0, None

    def reset_puck(self, cell: Cell) -> None:
        if self.fault is not None:
            raise self.fault
        super().reset_puck(cell)
        self.trajectory += 1
        self.looks_in_this_trajectory = 0

    def observe(self):
        from lfp_baxter.core.types import JointState, Observation, ViewCheck

        self.views += 1
        self.looks_in_this_trajectory += 1
        first_look = self.looks_in_this_trajectory == 1
        corrections = ({"kind": "camera-pose", "moved_m": 0.004},) if self.trajectory == 2 and first_look else ()
        if self.trajectory == 3 and self.looks_in_this_trajectory == 2:
            self.fault = RoomChangedError("the camera moved 4.0 cm and 6.0 degrees since calibration: recalibrate")
            raise self.fault
        return Observation(np.zeros((4, 4, 3), np.uint8), float(self.views), JointState((), [], [], 0.0),
                           check=ViewCheck(0.2 if self.trajectory == 1 else 0.3, (0.9, 0.9, 0.92), corrections))

    def recover(self) -> None:
        if self.fault is not None:
            raise self.fault

    def true_room_change(self) -> dict:
        return {"changed": self.trajectory >= 2, "frame": self.views}


def test_the_drift_record_keeps_each_views_check_and_a_room_fault_stops_the_run_once(tmp_path, capsys):
    task = TASKS["movetopos"]
    starts = [Cell(14, 3), Cell(14, 4), Cell(14, 5), Cell(14, 6), Cell(14, 7)]
    log = tmp_path / "log.jsonl"
    results = evaluate(DriftingDriver(), AlwaysUpPolicy(), task, starts=starts, jsonl_path=log, progress=False)
    assert len(results) == 3  # stopped on the fault: the last two starts not run
    assert results[0].success and results[1].success and not results[2].success
    assert results[2].error.startswith("RoomChangedError: the camera moved 4.0 cm")
    assert [c["camera_residual_px"] for c in results[0].checks] == [0.2] * results[0].steps
    assert results[1].corrections == [{"kind": "camera-pose", "moved_m": 0.004}]
    assert results[0].true_room == {"changed": False, "frame": 5} and results[1].true_room["changed"]
    lines = [json.loads(line) for line in log.read_text().splitlines()]
    assert len(lines) == 3 and lines[1]["checks"][0]["corrections"][0]["kind"] == "camera-pose"
    assert TrajectoryResult.from_dict(lines[1]) == results[1]
    assert "stopped, 2 of 5 starts not run: RoomChangedError: the camera moved" in capsys.readouterr().err
    room = summarise(results)["movetopos"]["sequence"]["room"]
    assert room["corrections"] == {"camera-pose": 1} and room["faults"] == 1
    assert room["change_at"] == 1 and room["lost_after_change"] == 1  # the one under way when it faulted
    assert room["fault"].startswith("RoomChangedError: the camera moved 4.0 cm")
    assert room["camera_residual_px_max"] == 0.3 and room["light_range"] == [0.9, 0.92]
    from lfp_baxter.lfp.evaluation.room_changes import room_figures
    assert room_figures(results, starts_planned=len(starts))["not_run"] == 2
    assert "room" not in summarise([r for r in evaluate(GridDriver(), AlwaysUpPolicy(), task, starts=starts[:1],
                                                          progress=False)])["movetopos"]["sequence"]


class FlakyRobotDriver(GridDriver):
    """Test double of a robot whose stream stops now and then: the first ``faults`` trajectories
    from ``flaky_start`` end in a robot fault mid-way; ``recover`` works unless told it cannot."""

    def __init__(self, flaky_start: Cell, faults: int, recovers: bool = True):
        self.flaky_start, self.faults_left, self.recovers = flaky_start, faults, recovers
        self.recovered = 0

    def reset_puck(self, cell: Cell) -> None:
        super().reset_puck(cell)
        self.start = cell

    def perform(self, action) -> ActionOutcome:
        if self.start == self.flaky_start and self.faults_left:
            self.faults_left -= 1
            raise StaleFrameError("no joint state from the bridge in the last 0.5 s")
        return super().perform(action)

    def recover(self) -> None:
        if not self.recovers:
            raise DriverError("the robot is still in fault: e-stop pressed (release it, reset and enable the robot)")
        self.recovered += 1


def test_a_start_ended_by_a_robot_fault_is_handed_back_and_scored_once(tmp_path, capsys):
    task, starts = TASKS["movetopos"], [Cell(14, 3), Cell(14, 4), Cell(14, 5)]
    log = tmp_path / "log.jsonl"
    driver = FlakyRobotDriver(Cell(14, 4), faults=1)
    results = evaluate(driver, AlwaysUpPolicy(), task, starts=starts, jsonl_path=log)
    assert [r.start for r in results] == starts and all(r.success for r in results)
    assert results[1].handed_back == ("StaleFrameError: no joint state from the bridge in the last 0.5 s",)
    assert results[0].handed_back == () == results[2].handed_back and driver.recovered == 1
    lines = [json.loads(line) for line in log.read_text().splitlines()]
    assert [line["start"] for line in lines] == [s.as_list() for s in starts]  # each start once
    assert "handed_back" not in lines[0] and TrajectoryResult.from_dict(lines[1]) == results[1]
    err = capsys.readouterr().err
    assert "handed back (1 of at most 2)" in err and "after 1 handed back" in err


def test_a_start_whose_every_run_ends_in_a_robot_fault_is_one_failure_with_its_reason():
    task, start = TASKS["movetopos"], Cell(14, 4)
    driver = FlakyRobotDriver(start, faults=10)
    result, = evaluate(driver, AlwaysUpPolicy(), task, starts=[start], progress=False)
    assert not result.success and result.error.startswith("StaleFrameError: no joint state")
    assert len(result.handed_back) == MAX_HAND_BACKS and driver.recovered == MAX_HAND_BACKS + 1


def test_a_robot_that_cannot_recover_stops_the_run_once_keeping_the_failed_start(tmp_path, capsys):
    task, starts = TASKS["movetopos"], [Cell(14, 3), Cell(14, 4), Cell(14, 5)]
    log = tmp_path / "log.jsonl"
    results = evaluate(FlakyRobotDriver(Cell(14, 4), faults=1, recovers=False), AlwaysUpPolicy(), task,
                       starts=starts, jsonl_path=log, progress=False)
    assert len(results) == 2 and results[0].success and results[1].error.startswith("StaleFrameError")
    assert len(log.read_text().splitlines()) == 2  # the failed start is kept, the last not run
    assert "stopped, 1 of 3 starts not run: DriverError: the robot is still in fault: e-stop" in capsys.readouterr().err
