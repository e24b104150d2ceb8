"""Running a policy from every start of a task, and the paper's Table I and II figures.

:func:`evaluate` runs :func:`lfp_baxter.lfp.evaluation.trajectory.run_trajectory` from each start and appends one JSON line
per trajectory to a log as it goes (so a long run that stops keeps what it finished).
:func:`summarise` turns results into the figures ``docs/protocol.md`` defines, as
fractions in [0, 1], with None wherever a figure's group is empty. The same evaluation over
several robots, the starts spread over them: :meth:`lfp_baxter.lfp.runtime.fleet.Fleet.evaluate`.
:func:`cell_mismatches` counts where the cells the camera saw differ from a simulation's truth.
"""

from __future__ import annotations

import statistics
import sys
from collections import defaultdict
from collections.abc import Iterable, Sequence
from contextlib import nullcontext
from dataclasses import replace
from pathlib import Path

from lfp_baxter.core.errors import DriverError, RoomChangedError
from lfp_baxter.core.grid import Cell
from lfp_baxter.lfp.policy.action_selection import Policy
from lfp_baxter.lfp.evaluation.room_changes import is_room_fault, room_figures
from lfp_baxter.lfp.evaluation.trajectory import TrajectoryResult, run_trajectory
from lfp_baxter.lfp.tasks.catalogue import Task


#: A start that ended in a robot fault runs again, from scratch, at most this many times.
MAX_HAND_BACKS = 2


def evaluate(driver, policy: Policy, task: Task, starts: Sequence[Cell] | None = None,
             max_steps: int = 50, jsonl_path: str | Path | None = None,
             progress: bool = True, recorder=None) -> list[TrajectoryResult]:
    """One trajectory per start (default: all of ``task.starts``), logged to ``jsonl_path``
    (and, with ``recorder``, a :class:`lfp_baxter.lfp.evaluation.loop_recording.LoopRecorder`, to a Rerun recording).

    A trajectory that ends in a driver error is followed by ``driver.recover()``. Where the error
    was the robot itself failing (``RobotFaultError``: a stream that stopped, a link lost, a
    robot that stopped answering), the trajectory says nothing of the policy: the start is handed
    back, run again from scratch once the robot recovered, at most ``MAX_HAND_BACKS`` times; the
    result kept says which faults ended the runs before it (``TrajectoryResult.handed_back``),
    and a start whose every run ended so counts as a failure with its reason. Any other driver
    error (the arm could not move the puck) is a failure of the task, with its reason
    (``TrajectoryResult.error``). Every start is scored exactly once.

    A trajectory that ends because the room changed past what the robot can follow
    (``RoomChangedError``: the camera moved too far, the table too bright to measure), or a robot
    that cannot recover, stops the evaluation there, saying so once: the starts left are not run
    (fewer results than starts), not failed one by one."""
    starts = task.starts if starts is None else tuple(starts)
    if jsonl_path is not None:
        Path(jsonl_path).parent.mkdir(parents=True, exist_ok=True)
    results = []
    with open(jsonl_path, "a", encoding="utf-8") if jsonl_path is not None else nullcontext() as log:
        for index, start in enumerate(starts, 1):
            result, stopped = _run_start(driver, policy, task, start, max_steps, recorder, progress)
            results.append(result)
            if log is not None:  # append and flush per trajectory: a stopped run keeps its lines
                log.write(result.to_json() + "\n")
                log.flush()
            if progress:
                verdict = "success" if result.success else "failure"
                again = f", after {len(result.handed_back)} handed back" if result.handed_back else ""
                print(f"[{index}/{len(starts)}] {task.name} {result.mode} from {start}: {verdict} "
                      f"in {result.steps} steps (ground truth {result.ground_truth_length}){again}",
                      file=sys.stderr, flush=True)
            if stopped is not None:
                print(f"evaluate: {task.name} {result.mode}: stopped, {len(starts) - index} of {len(starts)} starts "
                      f"not run: {type(stopped).__name__}: {stopped}", file=sys.stderr, flush=True)
                break
    return results


def _run_start(driver, policy: Policy, task: Task, start: Cell, max_steps: int, recorder,
               progress: bool) -> tuple[TrajectoryResult, DriverError | None]:
    """The one result of ``start`` (its robot-fault runs handed back) and, where the evaluation
    must stop after it, why."""
    handed_back: list[str] = []
    while True:
        result = run_trajectory(driver, policy, task, start, max_steps=max_steps, recorder=recorder)
        if is_room_fault(result):
            return replace(result, handed_back=tuple(handed_back)), RoomChangedError(result.error.partition(": ")[2])
        if result.error is None:
            return replace(result, handed_back=tuple(handed_back)), None
        # The robot is brought back to go on (a driver that cannot recover stops the evaluation).
        print(f"evaluate: {task.name} {result.mode} from {start}: {result.error}; recovering the driver",
              file=sys.stderr, flush=True)
        try:
            driver.recover()
        except DriverError as fault:
            return replace(result, handed_back=tuple(handed_back)), fault
        if not result.robot_fault or len(handed_back) >= MAX_HAND_BACKS:
            return replace(result, handed_back=tuple(handed_back)), None
        handed_back.append(result.error)
        if progress:
            print(f"evaluate: {task.name} {result.mode} from {start}: handed back ({len(handed_back)} of at most "
                  f"{MAX_HAND_BACKS}): the robot recovered, the start runs again", file=sys.stderr, flush=True)


def _share(flags: list[bool]) -> float | None:
    return sum(flags) / len(flags) if flags else None


def _figures(results: list[TrajectoryResult], mode: str) -> dict:
    successes = [r for r in results if r.success]
    failures = [r for r in results if not r.success]
    extra = [r.extra_steps for r in successes if r.deviated]
    figures = {
        "trajectories": len(results),
        "success_rate": _share([r.success for r in results]),
        "no_deviation_rate": _share([not r.deviated for r in successes]),
        "extra_steps": ({"median": statistics.median(extra), "max": max(extra), "min": min(extra)}
                        if extra else None),
    }
    room = room_figures(results)
    if room is not None:  # the drift record's figures (lfp_baxter.lfp.evaluation.room_changes)
        figures["room"] = room
    if mode == "single":  # Table II
        success_correct = _share([r.first_action_correct for r in successes])
        failure_correct = _share([r.first_action_correct for r in failures])
        figures["correct_single_image_action_rate"] = _share([r.first_action_correct for r in results])
        figures["first_state"] = {
            "success_correct": success_correct,
            "success_incorrect": None if success_correct is None else 1.0 - success_correct,
            "failure_correct": failure_correct,
            "failure_incorrect": None if failure_correct is None else 1.0 - failure_correct,
        }
    return figures


def summarise(results: Iterable[TrajectoryResult]) -> dict:
    """``{task: {mode: figures}}``; one metric per (task, mode), else a ValueError."""
    groups: dict[tuple[str, str], list[TrajectoryResult]] = defaultdict(list)
    for result in results:
        groups[result.task, result.mode].append(result)
    summary: dict[str, dict[str, dict]] = {}
    for (task, mode), group in groups.items():
        metrics = sorted({r.metric for r in group})
        if len(metrics) > 1:
            raise ValueError(f"{task} {mode}: results of several metrics {metrics}; summarise each on its own")
        summary.setdefault(task, {})[mode] = _figures(group, mode)
    return summary


def cell_mismatches(results: Iterable[TrajectoryResult]) -> dict:
    """Where the cell the camera saw (``visited``, the start's included) differs from the
    backend's true cell (``TrajectoryResult.true_cells``): ``{"mismatches", "compared",
    "groups": {"TASK/MODE": {"mismatches", "compared"}}}``. ``mismatches`` is None where nothing
    had a truth to compare with (a real robot)."""
    groups: dict[str, list[int]] = {}
    for result in results:
        wrong, compared = result.cell_mismatches
        group = groups.setdefault(f"{result.task}/{result.mode}", [0, 0])
        group[0] += wrong
        group[1] += compared

    def entry(wrong: int, compared: int) -> dict:
        return {"mismatches": wrong if compared else None, "compared": compared}

    return {**entry(sum(w for w, _ in groups.values()), sum(c for _, c in groups.values())),
            "groups": {key: entry(*counts) for key, counts in sorted(groups.items())}}
