"""The stand-in's robot state as ``/robot/state`` reports it: enabled, e-stopped, in error, and
the topics a fault has silenced.

What Baxter enforces: nothing moves unless the robot is enabled; an e-stop disables it until the
button is released, the operator resets (``/robot/set_super_reset``) and enables it
(``/robot/set_super_enable``) again; an enable is refused while it is e-stopped.
"""

from __future__ import annotations

import logging
import threading

__all__ = ["DROPPABLE_TOPICS", "RobotState"]

log = logging.getLogger("baxter_stand_in")

#: The topics a fault can silence (``drop:T``) and bring back (``restore:T``).
#: ``trajectory_action``: the action server stalls (a goal gets no status nor result, nothing moves).
DROPPABLE_TOPICS = ("joint_states", "camera", "gripper_state", "robot_state", "trajectory_action")
#: The faults after which the arm is braked where it is.
BRAKING_FAULTS = ("estop", "disable", "error")


class RobotState:
    """``assembly_state``: baxter_core_msgs/AssemblyState (its constants, and ``message``'s class)."""

    def __init__(self, assembly_state) -> None:
        self._A = assembly_state
        self._lock = threading.Lock()
        self.enabled, self.stopped, self.error = True, False, False
        self.estop_button = assembly_state.ESTOP_BUTTON_UNPRESSED
        self.dropped: set[str] = set()

    def can_move(self) -> str | None:
        """Why the arm may not move now, or None."""
        with self._lock:
            if self.stopped:
                return "the robot is e-stopped"
            if self.error:
                return "the robot is in error"
            if not self.enabled:
                return "the robot is disabled"
        return None

    def message(self):
        """The state as an AssemblyState message."""
        A = self._A
        with self._lock:
            return A(ready=self.enabled and not self.stopped, enabled=self.enabled, stopped=self.stopped,
                     error=self.error, estop_button=self.estop_button,
                     estop_source=A.ESTOP_SOURCE_USER if self.stopped else A.ESTOP_SOURCE_NONE)

    def enable(self, on: bool) -> None:
        """The operator's ``/robot/set_super_enable``: refused while e-stopped; enabling clears an error."""
        with self._lock:
            if on and self.stopped:
                log.warning("enable refused: the robot is e-stopped (release the button, then reset)")
            else:
                self.enabled, self.error = bool(on), False if on else self.error

    def reset(self) -> None:
        """The operator's ``/robot/set_super_reset``: refused while the button is pressed; the
        robot is left disabled (the operator enables it next)."""
        A = self._A
        with self._lock:
            if self.estop_button == A.ESTOP_BUTTON_PRESSED:
                log.warning("reset refused: the e-stop button is still pressed")
            else:
                self.stopped, self.error, self.enabled = False, False, False
                self.estop_button = A.ESTOP_BUTTON_UNPRESSED

    def apply(self, fault: str) -> bool:
        """The fault ``estop``, ``release_estop``, ``disable``, ``error``, ``drop:TOPIC`` or
        ``restore:TOPIC``; True when the arm must now be braked where it is. ValueError for
        anything else."""
        A = self._A
        kind, _, topic = fault.partition(":")
        with self._lock:
            if kind == "estop":
                self.stopped, self.enabled, self.estop_button = True, False, A.ESTOP_BUTTON_PRESSED
            elif kind == "release_estop":
                if self.stopped:
                    self.estop_button = A.ESTOP_BUTTON_RELEASED
            elif kind == "disable":
                self.enabled = False
            elif kind == "error":
                self.error, self.enabled = True, False
            elif kind in ("drop", "restore"):
                if topic not in DROPPABLE_TOPICS:
                    raise ValueError(f"can drop only {', '.join(DROPPABLE_TOPICS)}, not {topic!r}")
                (self.dropped.add if kind == "drop" else self.dropped.discard)(topic)
            else:
                raise ValueError(f"unknown fault {fault!r} (estop, release_estop, disable, error, drop:T, restore:T)")
        return kind in BRAKING_FAULTS
