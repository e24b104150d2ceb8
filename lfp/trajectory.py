"""The closed loop: one trajectory of a policy on a robot, and how the scorer judges it.

:func:`run_trajectory` puts the puck at a start, then repeats Algorithm 1's step through a driver
(observe, decide, perform) until the puck reaches the start's own goal or the steps run out.
The policy (:mod:`lfp.policy`) only decides; the goal is known here, to the scorer, never to the
policy (``shared/notes/protocol.md``: "A trajectory is successful if the object arrives at the
ground truth final location"). A driver is anything with ``reset_puck``, ``observe`` and
``perform``; one whose observation or motion fails ends the trajectory as a failure that names
the error, so an evaluation can go on with the next start.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import TYPE_CHECKING

from drivers.errors import DriverError  # the driver interface's errors (no backend is imported)
from lfp.grid import Action, Cell
from lfp.policy import Policy
from lfp.tasks import Task

if TYPE_CHECKING:  # type hints only
    from drivers.base import RobotDriver
    from lfp.recording import LoopRecorder


@dataclass
class TrajectoryResult:
    """One trajectory and how the scorer judged it (``shared/notes/protocol.md``)."""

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
    robot: str | None = None  # which robot of a fleet ran it (lfp.fleet); None: the only one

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
            # Only a fleet names the robot: one robot's lines stay as they always were.
            **({"robot": self.robot} if self.robot is not None else {}),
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
        )


def run_trajectory(driver: RobotDriver, policy: Policy, task: Task, start: Cell,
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
    visited, actions, scores = [start], [], []
    success, error = start == goal, None
    try:
        driver.reset_puck(start)
        policy.reset()
        while not success and len(actions) < max_steps:
            if recorder is not None:
                recorder.next_step()
            decision = policy.decide(driver.observe().image)
            outcome = driver.perform(decision.action)
            if recorder is not None:
                recorder.log_decision(decision, visited[-1], outcome.cell, len(actions))
            visited.append(outcome.cell)
            actions.append(Action.parse(decision.action))
            scores.append(decision.scores_by_metric)
            success = outcome.cell == goal
    except DriverError as failure:
        error = f"{type(failure).__name__}: {failure}"
        success = False
    steps = len(actions)
    deviated = tuple(visited) != expert_path
    result = TrajectoryResult(
        task=task.name, mode=policy.mode, metric=policy.metric, start=start,
        visited=visited, actions=actions, scores=scores, success=success, steps=steps,
        ground_truth_length=len(expert_path) - 1, deviated=deviated,
        extra_steps=steps - (len(expert_path) - 1) if success and deviated else None,
        first_action_correct=bool(actions) and actions[0] == task.expert_action(start),
        error=error,
    )
    if recorder is not None:
        recorder.log_result(result)
    return result
