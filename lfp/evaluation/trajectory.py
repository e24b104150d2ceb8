"""The closed loop: one trajectory of a policy on a robot, and how the scorer judges it.

:func:`run_trajectory` puts the puck at a start, then repeats Algorithm 1's step through a driver
(observe, decide, perform) until the puck reaches the start's own goal or the steps run out.
The policy (:mod:`lfp_baxter.lfp.policy.action_selection`) only decides (an action, or with a look-ahead a plan of two,
performed whole); where the policy asks for a recovery (:mod:`lfp_baxter.lfp.policy.loop_breaking`), a step after the
puck was seen again in a cell it had been in does something else once. The goal is known here,
to the scorer, never to the policy (``docs/protocol.md``: "A trajectory is successful if the object arrives at the
ground truth final location"). A driver is anything with ``reset_puck``, ``observe`` and
``perform``; one whose observation or motion fails ends the trajectory as a failure that names
the error, so an evaluation can go on with the next start. Where the error was the robot itself
failing (``lfp_baxter.core.errors.RobotFaultError``: a lost link, a robot that stopped answering, stale
frames or states), the result says so (``TrajectoryResult.robot_fault``): it is then no verdict
on the policy, and a fleet runs the start again on another robot.

A backend that knows where the puck really is (the sim) has its true cell recorded beside each
cell the camera saw (``TrajectoryResult.true_cells``), to count where they differ; nothing
decides or scores with it: success is what the camera saw.

The drift record: where the driver checks its room in each view (``Observation.check``: the
camera's residual against its pose, the light against calibration's, the corrections it made),
each decision's check is kept (``TrajectoryResult.checks``); a backend that knows how its room
was changed (the sim's changes over time) has that truth kept at the trajectory's end
(``TrajectoryResult.true_room``), recorded only, to tell the starts run after a change.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import TYPE_CHECKING

from lfp_baxter.core.errors import DriverError, RobotFaultError
from lfp_baxter.core.grid import Action, Cell
from lfp_baxter.core.robot import Robot
from lfp_baxter.lfp.policy.action_selection import Policy
from lfp_baxter.lfp.policy.loop_breaking import RecoveringDecisions
from lfp_baxter.lfp.tasks.catalogue import Task

if TYPE_CHECKING:  # a type hint only: loop_recording imports rerun-sdk, the optional 'record' extra
    from lfp_baxter.lfp.evaluation.loop_recording import LoopRecorder


@dataclass
class TrajectoryResult:
    """One trajectory and how the scorer judged it (``docs/protocol.md``)."""

    task: str
    mode: str
    metric: str
    start: Cell
    visited: list[Cell]  # start first, then the cell after every step (blocked steps repeat it)
    actions: list[Action]
    scores: list[dict[str, dict[str, float]]]  # per step: metric -> action value -> score
    success: bool
    steps: int
    ground_truth_length: int
    deviated: bool
    extra_steps: int | None  # steps - ground truth, only for successful deviated trajectories
    first_action_correct: bool
    error: str | None = None  # why the robot could not go on (the trajectory then failed)
    robot: str | None = None  # which robot of a fleet ran it (lfp_baxter.lfp.runtime.fleet); None: the only one
    recoveries: int = 0  # steps the recovery (lfp_baxter.lfp.policy.loop_breaking) changed
    plans: list[list[str]] | None = None  # horizon 2: the actions of each decision, in order
    # Parallel to ``visited``: the backend's true cell of the puck there (the start's after the
    # reset), None where it has none; None for a backend with no truth at all. Recorded only.
    true_cells: list[Cell | None] | None = None
    # The error was the robot itself failing (``lfp_baxter.core.errors.RobotFaultError``: a bridge lost or
    # hung, a driver no longer active, stale frames or states), not the task going wrong: the
    # trajectory says nothing of the policy. Not written to results.
    robot_fault: bool = False
    # Per decision: what the driver checked of its room in the view decided on
    # (``lfp_baxter.core.types.ViewCheck.to_dict``); None for a driver that checks nothing.
    checks: list[dict] | None = None
    # The backend's truth of how its room has been changed so far, at the trajectory's end (the
    # sim's changes over time); None for a backend with no truth. Recorded only.
    true_room: dict | None = None
    # The robot faults that ended earlier runs of this start, in order: each was handed back (the
    # driver recovered, the start ran again from scratch) and none is scored (lfp_baxter.lfp.evaluation.evaluate).
    handed_back: tuple[str, ...] = ()

    @property
    def corrections(self) -> list[dict]:
        """Every correction the driver made of its view of the room during the trajectory."""
        return [c for check in self.checks or [] for c in check.get("corrections", [])]

    @classmethod
    def scored(cls, task: Task, policy: Policy, start: Cell, visited: list[Cell], actions: list[Action],
               scores: list, success: bool, error: str | None, recoveries: int, plans: list[list[str]],
               true_cells: list[Cell | None], robot_fault: bool, checks: list[dict] | None = None,
               true_room: dict | None = None) -> TrajectoryResult:
        """A trajectory as the scorer judges it (``docs/protocol.md``): its length against the
        ground truth, whether it deviated from the expert path, whether its first action was right."""
        steps = len(actions)
        ground_truth = task.ground_truth_length(start)  # the robot's steps along the expert path
        deviated = not task.follows_expert(start, visited)
        return cls(
            task=task.name, mode=policy.mode, metric=policy.metric, start=start,
            visited=visited, actions=actions, scores=scores, success=success, steps=steps,
            ground_truth_length=ground_truth, deviated=deviated,
            extra_steps=steps - ground_truth if success and deviated else None,
            # A human move the robot lacks (a diagonal step) is begun right by either of its parts.
            first_action_correct=bool(actions) and actions[0] in task.expert_first_actions(start),
            error=error, recoveries=recoveries,
            plans=plans if getattr(policy, "horizon", 1) > 1 else None,
            true_cells=true_cells if any(c is not None for c in true_cells) else None,
            robot_fault=robot_fault,
            checks=checks if checks else None, true_room=true_room,
        )

    @property
    def cell_mismatches(self) -> tuple[int, int]:
        """(cells the camera saw where the truth differs, cells with a truth to compare)."""
        pairs = [(seen, true) for seen, true in zip(self.visited, self.true_cells or []) if true is not None]
        return sum(seen != true for seen, true in pairs), len(pairs)

    def to_dict(self) -> dict:
        return {
            "task": self.task, "mode": self.mode, "metric": self.metric,
            "start": self.start.as_list(),
            "visited": [c.as_list() for c in self.visited],
            "actions": [a.value for a in self.actions],
            "scores": self.scores,
            "success": self.success, "steps": self.steps,
            "ground_truth_length": self.ground_truth_length,
            "deviated": self.deviated, "extra_steps": self.extra_steps,
            "first_action_correct": self.first_action_correct,
            "error": self.error,
            # Only a fleet names the robot, only a recovery or a look-ahead adds its fields: a
            # plain run's lines hold only the fields every run has.
            **({"robot": self.robot} if self.robot is not None else {}),
            **({"recoveries": self.recoveries} if self.recoveries else {}),
            **({"plans": self.plans} if self.plans is not None else {}),
            **({"true_cells": [None if c is None else c.as_list() for c in self.true_cells]}
               if self.true_cells is not None else {}),
            **({"checks": self.checks} if self.checks is not None else {}),
            **({"true_room": self.true_room} if self.true_room is not None else {}),
            **({"handed_back": list(self.handed_back)} if self.handed_back else {}),
        }

    def to_json(self) -> str:
        """One JSON line (no newline)."""
        return json.dumps(self.to_dict(), separators=(",", ":"))

    @classmethod
    def from_dict(cls, data: dict) -> TrajectoryResult:
        return cls(
            task=data["task"], mode=data["mode"], metric=data["metric"],
            start=Cell.from_sequence(data["start"]),
            visited=[Cell.from_sequence(c) for c in data["visited"]],
            actions=[Action.parse(a) for a in data["actions"]],
            scores=data["scores"], success=data["success"], steps=data["steps"],
            ground_truth_length=data["ground_truth_length"], deviated=data["deviated"],
            extra_steps=data["extra_steps"], first_action_correct=data["first_action_correct"],
            error=data.get("error"), robot=data.get("robot"),
            recoveries=data.get("recoveries", 0), plans=data.get("plans"),
            true_cells=(None if data.get("true_cells") is None else
                        [None if c is None else Cell.from_sequence(c) for c in data["true_cells"]]),
            checks=data.get("checks"), true_room=data.get("true_room"),
            handed_back=tuple(data.get("handed_back", ())),
        )


def run_trajectory(driver: Robot, policy: Policy, task: Task, start: Cell,
                   max_steps: int = 50, recorder: LoopRecorder | None = None) -> TrajectoryResult:
    """Run ``policy`` from ``start`` until the puck reaches the start's own goal or ``max_steps``.

    The goal is ``task.expert_path(start)[-1]``; only this scoring uses it, never the policy.
    Blocked moves count as steps. The visited cells are the driver's outcomes' cells. A driver
    error (the arm could not move the puck, the camera failed) ends the trajectory as a failure
    with ``error`` set; the driver is left in whatever state the error put it in.
    ``recorder`` (attached to ``driver``) logs every step: what the driver saw and did, and what
    the policy predicted, scored and chose.
    """
    expert_path = task.expert_path(start)
    goal = expert_path[-1]
    if recorder is not None:
        recorder.begin_trajectory(f"{task.name}, {policy.mode} mode, {policy.metric}, from {start} (goal {goal})")
    visited, actions, scores, checks = [start], [], [], []
    true_cells: list[Cell | None] = [None]  # beside visited: the backend's truth, never decided on
    success, error, robot_fault = start == goal, None, False
    decisions, plans = RecoveringDecisions(policy), []
    try:
        driver.reset_puck(start)
        true_cells[0] = _true_cell_now(driver)
        policy.reset()
        while not success and len(actions) < max_steps:
            if recorder is not None:
                recorder.next_step()
            observation = driver.observe()
            check = getattr(observation, "check", None)  # a driver that checks nothing has none
            if check is not None:
                checks.append(check.to_dict())
            decision = decisions.decide(observation.image, visited)
            plan = decision.plan
            before, performed = visited[-1], []
            plans.append(performed)
            for action in plan:  # a plan of two (horizon 2) is performed whole
                outcome = driver.perform(action)
                performed.append(Action.parse(action).value)
                visited.append(outcome.cell)
                true_cells.append(_true_cell(outcome))
                actions.append(Action.parse(action))
                scores.append(decision.scores_by_metric)
                success = outcome.cell == goal
                if success or len(actions) >= max_steps:
                    break
            if recorder is not None:
                recorder.log_decision(decision, before, visited[-1], len(actions) - 1)
    except DriverError as failure:
        error = f"{type(failure).__name__}: {failure}"
        success, robot_fault = False, isinstance(failure, RobotFaultError)
    result = TrajectoryResult.scored(task, policy, start, visited, actions, scores, success, error,
                                     decisions.recoveries, plans, true_cells, robot_fault, checks,
                                     _true_room(driver))
    if recorder is not None:
        recorder.log_result(result)
    return result


def _true_cell(outcome) -> Cell | None:
    """The backend's true cell after an action (the sim's ``ActionOutcome.detail["true_cell"]``)."""
    true = (getattr(outcome, "detail", None) or {}).get("true_cell")
    return None if true is None else Cell.from_sequence(true)


def _true_room(driver) -> dict | None:
    """The backend's truth of its room's changes so far (the sim's ``true_room_change()``); None
    for one that has none."""
    truth = getattr(driver, "true_room_change", None)
    return None if truth is None else truth()


def _true_cell_now(driver) -> Cell | None:
    """The backend's true cell of the puck now, from a driver that has ``true_puck_cell()``
    (the sim: (cell, distance to its centre)); None for one that has no truth."""
    truth = getattr(driver, "true_puck_cell", None)
    return None if truth is None else truth()[0]
