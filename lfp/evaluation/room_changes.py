"""What a run's drift record says: the corrections the robot made of its view of the room, the
faults it could not correct, and the starts lost after the room changed.

Every trajectory keeps, per decision, what the driver checked of its room in that view
(``TrajectoryResult.checks``: the camera's residual against its pose, the light against
calibration's, the corrections made). A backend that knows how it changed its room (the sim's
changes over time) keeps that truth at each trajectory's end (``TrajectoryResult.true_room``);
the run's *change* is then the first trajectory by whose end the truth says the room had changed,
else (a real robot) the first trajectory in which the robot made a correction or faulted.
A start *lost after the change* is one from there on that failed; a start *not run* is one the
evaluation never reached because the robot stopped on a fault it could not correct
(``lfp_baxter.core.errors.RoomChangedError``).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence

__all__ = ["ROOM_FAULT", "change_index", "is_room_fault", "room_figures"]

ROOM_FAULT = "RoomChangedError"  # how a room fault's error text begins (``TrajectoryResult.error``)


def is_room_fault(result) -> bool:
    """Did the trajectory end on a change of the room the robot could not follow?"""
    return (result.error or "").startswith(f"{ROOM_FAULT}:")


def change_index(results: Sequence) -> int | None:
    """The index of the trajectory during which the room changed (see the module docstring), or
    None where nothing says it did."""
    truths = [r.true_room for r in results]
    if any(t is not None for t in truths):
        return next((i for i, t in enumerate(truths) if t is not None and t.get("changed")), None)
    return next((i for i, r in enumerate(results) if r.corrections or is_room_fault(r)), None)


def room_figures(results: Sequence, starts_planned: int | None = None) -> dict | None:
    """The drift record's figures of one (task, mode) group, None where no trajectory kept checks:
    ``corrections`` (count per kind), ``faults`` (room faults: their first text), ``change_at``
    (index of the trajectory of the change, or None), ``lost_after_change``, ``not_run`` (of
    ``starts_planned``), the largest camera residual seen and the light's range."""
    if not any(r.checks for r in results):
        return None
    kinds = Counter(c.get("kind", "?") for r in results for c in r.corrections)
    residuals = [c["camera_residual_px"] for r in results for c in r.checks or []
                 if c.get("camera_residual_px") is not None]
    lights = [min(c["light"]) for r in results for c in r.checks or [] if c.get("light") is not None]
    lights_high = [max(c["light"]) for r in results for c in r.checks or [] if c.get("light") is not None]
    at = change_index(results)
    faults = [r.error for r in results if is_room_fault(r)]
    return {
        "corrections": dict(sorted(kinds.items())),
        "faults": len(faults), "fault": faults[0] if faults else None,
        "change_at": at,
        "lost_after_change": 0 if at is None else sum(not r.success for r in results[at:]),
        "not_run": 0 if starts_planned is None else max(starts_planned - len(results), 0),
        "camera_residual_px_max": max(residuals) if residuals else None,
        "light_range": [min(lights), max(lights_high)] if lights else None,
    }
