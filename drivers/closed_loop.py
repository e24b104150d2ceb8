"""A grid action closed through the camera: look, pick where the puck is seen, look again.

Every backend performs a grid action this way (the simulation in physics, the Zenoh client
through its bridge), so an outcome says what the robot's camera saw, never where the robot
believes it put the puck:

  look      the puck's position and cell in the arm-removed image (``calibration.puck_locator``);
            not seen whole (the arm rests over it after a miss, say): swing the arm clear, look again
  move      a pick at the seen position, a place at the centre of the target cell
  look      the cell the outcome reports, and how far the puck lies from the target's centre
  re-grasp  not within tolerance of the target's centre: one more pick from where it is seen
  fail      still not there: ``MotionError`` naming both positions

A real gripper can close on air (a slipped or offset grasp): the move reports it and the second
look catches it, so a miss is never scored as a success and the next pick never closes on
nothing.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from drivers.errors import MotionError
from drivers.types import ActionOutcome
from lfp.grid import Action, Cell

MAX_ATTEMPTS = 2  # the move, and one re-grasp from where the puck is seen


def perform_grid_action(
    action: Action,
    grid,
    workspace,
    tolerance_m: float,
    look: Callable[[], object],
    move: Callable[[Cell, np.ndarray, Cell], dict],
    clear_view: Callable[[], None] | None = None,
) -> ActionOutcome:
    """One grid action, closed through the camera.

    ``look()`` returns a ``PuckSighting`` of the scene as it is now. ``move(cell, grasp_xy,
    target)`` picks the puck seen at ``grasp_xy`` (in ``cell``) and places it at the centre of
    ``target``; it returns what the robot reported (a detail dict, e.g. whether the gripper
    closed on something). ``clear_view()`` moves the arm where it hides nothing from the camera;
    it is called when a look does not find the puck, before looking once more (arm removal
    restores the table behind the arm, never a puck under it). The outcome's ``duration_s`` is
    left for the backend to fill in.
    """
    cleared = []

    def look_whole():
        sighting = look()
        if sighting.found or clear_view is None:
            return sighting
        clear_view()
        cleared.append(sighting.detail)
        return look()

    before = look_whole()
    if not before.found:
        raise MotionError(f"{action.value}: the camera does not see the puck ({before.status}: {before.detail})")
    start = before.cell
    target, moved = grid.step(start, action)
    if not moved:
        blocked = ActionOutcome.off_the_grid(action, start)
        return ActionOutcome(action, start, start, moved=False, detail={**blocked.detail, "seen": _seen(before)})
    centre = workspace.cell_centre_xy(target)
    attempts, seen = [], before
    while True:
        report = dict(move(seen.cell, seen.position_xy, target))
        after = look_whole()
        if not after.found:
            raise MotionError(f"{action.value} from {start}: after the move the camera does not see the puck "
                              f"({after.status}: {after.detail})")
        error = float(np.linalg.norm(after.position_xy - centre))
        attempts.append({"grasp_at_xy": seen.position_xy.tolist(), "seen_after": _seen(after),
                         "error_m": error, **report})
        if after.cell == target and error <= tolerance_m:
            return ActionOutcome(action, start, target, moved=True, detail={
                "seen_before": _seen(before), "observed_position_xy": after.position_xy.tolist(),
                "observed_error_m": error, "regrasps": len(attempts) - 1, "attempts": attempts,
                "looked_again_with_the_arm_clear": cleared})
        if len(attempts) >= MAX_ATTEMPTS:
            first, last = attempts[0]["seen_after"]["position_xy"], after.position_xy
            raise MotionError(
                f"{action.value} from {start}: the puck is not within {tolerance_m * 1000:.0f} mm of the centre "
                f"of {target} {_mm(centre)} after a re-grasp: seen at {_mm(first)} after the first move "
                f"and at {_mm(last)} ({after.cell}, {error * 1000:.1f} mm off) after the second")
        seen = after


def _seen(sighting) -> dict:
    return {"cell": [sighting.cell.x, sighting.cell.y], "position_xy": sighting.position_xy.tolist(),
            "confidence": float(sighting.confidence)}


def _mm(xy) -> str:
    x, y = (float(v) * 1000 for v in xy)
    return f"({x:.1f}, {y:.1f}) mm"
