"""A grid action closed through the camera: look, pick where the puck is seen, look again.

Every backend performs a grid action this way (the simulation in physics, the Zenoh client
through its bridge), so an outcome says what the robot's camera saw, never where the robot
believes it put the puck:

  look      the puck's position and cell in the arm-removed image (``lfp_baxter.calibration.perception.puck_locator``);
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

from lfp_baxter.core.errors import MotionError
from lfp_baxter.core.types import ActionOutcome
from lfp_baxter.core.grid import Action, Cell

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
    looker = _Looker(look, clear_view)
    before = looker.whole(f"{action.value}: ")
    start = before.cell
    target, moved = grid.step(start, action)
    if not moved:
        blocked = ActionOutcome.off_the_grid(action, start)
        return ActionOutcome(action, start, start, moved=False, detail={**blocked.detail, "seen": _seen(before)})
    detail = _carry(before, target, workspace, tolerance_m, looker, move, f"{action.value} from {start}")
    return ActionOutcome(action, start, target, moved=True, detail=detail)


def carry_puck(
    target: Cell,
    workspace,
    tolerance_m: float,
    look: Callable[[], object],
    move: Callable[[Cell, np.ndarray, Cell], dict],
    clear_view: Callable[[], None] | None = None,
) -> dict:
    """Carry the puck from wherever the camera sees it to the centre of ``target`` (any cell, not
    only a neighbour): how a real robot resets the puck to a start cell. The same looks,
    re-grasp and errors as a grid action; a puck seen within tolerance of the centre already
    is left alone. Returns the detail (seen positions, attempts)."""
    looker = _Looker(look, clear_view)
    before = looker.whole(f"carrying the puck to {target}: ")
    centre = workspace.cell_centre_xy(target)
    if before.cell == target and np.linalg.norm(before.position_xy - centre) <= tolerance_m:
        return {"seen_before": _seen(before), "observed_position_xy": before.position_xy.tolist(),
                "observed_error_m": float(np.linalg.norm(before.position_xy - centre)), "regrasps": 0,
                "attempts": [], "looked_again_with_the_arm_clear": looker.cleared}
    return _carry(before, target, workspace, tolerance_m, looker, move, f"carrying the puck from {before.cell}")


class _Looker:
    """Looks; when the puck is not seen, swings the arm clear (if it can) and looks once more."""

    def __init__(self, look, clear_view) -> None:
        self.look, self.clear_view, self.cleared = look, clear_view, []

    def __call__(self):
        sighting = self.look()
        if sighting.found or self.clear_view is None:
            return sighting
        self.clear_view()
        self.cleared.append(sighting.detail)
        return self.look()

    def whole(self, what: str):
        sighting = self()
        if not sighting.found:
            raise MotionError(f"{what}the camera does not see the puck ({sighting.status}: {sighting.detail})")
        return sighting


def _carry(before, target: Cell, workspace, tolerance_m: float, looker: _Looker, move, what: str) -> dict:
    """Move, look, and re-grasp once from where the puck is seen, until it lies within
    ``tolerance_m`` of ``target``'s centre; a second miss is a ``MotionError``."""
    centre = workspace.cell_centre_xy(target)
    attempts, seen = [], before
    while True:
        report = dict(move(seen.cell, seen.position_xy, target))
        after = looker.whole(f"{what}: after the move ")
        error = float(np.linalg.norm(after.position_xy - centre))
        attempts.append({"grasp_at_xy": seen.position_xy.tolist(), "seen_after": _seen(after),
                         "error_m": error, **report})
        if after.cell == target and error <= tolerance_m:
            return {"seen_before": _seen(before), "observed_position_xy": after.position_xy.tolist(),
                    "observed_error_m": error, "regrasps": len(attempts) - 1, "attempts": attempts,
                    "looked_again_with_the_arm_clear": looker.cleared}
        if len(attempts) >= MAX_ATTEMPTS:
            first, last = attempts[0]["seen_after"]["position_xy"], after.position_xy
            raise MotionError(
                f"{what}: the puck is not within {tolerance_m * 1000:.0f} mm of the centre "
                f"of {target} {_mm(centre)} after a re-grasp: seen at {_mm(first)} after the first move "
                f"and at {_mm(last)} ({after.cell}, {error * 1000:.1f} mm off) after the second")
        seen = after


def _seen(sighting) -> dict:
    diameter = getattr(sighting, "diameter_m", None)  # the measured puck, where the locator measures it
    return {"cell": [sighting.cell.x, sighting.cell.y], "position_xy": sighting.position_xy.tolist(),
            "confidence": float(sighting.confidence), **({} if diameter is None else {"diameter_m": float(diameter)})}


def _mm(xy) -> str:
    x, y = (float(v) * 1000 for v in xy)
    return f"({x:.1f}, {y:.1f}) mm"
