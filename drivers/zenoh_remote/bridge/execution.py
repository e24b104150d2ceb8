"""One accepted command on the bridge while it runs, and the result it ends in (§5, §7).

A trajectory is followed; a pick_place is handed to the hardware whole (``Hardware.pick_place``:
the gripper acts between its segments). ``keep_going`` is the bridge's: False once a stop was
asked for or the client's heartbeat is lost.
"""

from __future__ import annotations

import threading

import numpy as np

from lfp_baxter.core.errors import DriverError
from lfp_baxter.core.types import JointTrajectory
from lfp_baxter.drivers.hardware import Hardware, KeepGoing, PickPlaceMotion
from lfp_baxter.drivers.zenoh_remote.wire import messages

__all__ = ["Execution", "result_message", "run_on"]


class Execution:
    """One accepted command while it runs: a trajectory, or the three segments of a pick_place,
    its id, how far it got, and why it must stop (once asked)."""

    def __init__(self, kind: str, request_id: str, segments: tuple[JointTrajectory, ...]) -> None:
        self.kind = kind  # "trajectory" | "pick_place"
        self.id = request_id
        self.segments = segments
        self.segment = 1  # the one executing (or where it stopped)
        self.closed_on_object: bool | None = None  # what the gripper said after its close
        self.started = 0.0  # the robot's clock when execution began
        self.stop_reason: str | None = None  # set once, by stop, the watchdog or close
        self.reason_final = threading.Event()  # the stop reason will not change any more
        self.thread: threading.Thread | None = None
        self._guard = threading.Lock()

    @property
    def duration(self) -> float:
        return sum(segment.duration for segment in self.segments)

    def request_stop(self, reason: str, final: bool = True) -> bool:
        """Ask the executor to stop; True if this was the first request (its reason counts)."""
        with self._guard:
            if self.stop_reason is not None:
                return False
            self.stop_reason = reason
        if final:
            self.reason_final.set()
        return True

    def finish_reason(self, reason: str) -> None:
        """The stop handler's reason, once it has parsed the stop message."""
        self.stop_reason = reason
        self.reason_final.set()


def run_on(hardware: Hardware, execution: Execution, keep_going: KeepGoing) -> bool:
    """Execute the command on ``hardware``; False if ``keep_going`` stopped it on the way."""
    if execution.kind == "trajectory":
        return hardware.follow(execution.segments[0], keep_going)
    try:
        report = hardware.pick_place(PickPlaceMotion.from_segments(execution.segments), keep_going)
    except DriverError as failure:  # the result names the segment it failed in, where the hardware says
        if getattr(failure, "segment", None) is not None:
            execution.segment, execution.closed_on_object = int(failure.segment), _plain(failure.closed_on_object)
        raise
    execution.segment, execution.closed_on_object = int(report.segment), _plain(report.closed_on_object)
    return report.completed


def _plain(said: object) -> bool | None:
    # A hardware may answer with numpy's bool; the wire takes Python's, and a result that cannot
    # be encoded would cost the client its answer.
    return None if said is None else bool(said)


def result_message(execution: Execution, outcome: str, error: str | None, final: np.ndarray | None,
                   stamp: float) -> bytes:
    """The ``trajectory_result`` or ``pick_place_result`` that ends ``execution``; ``final``: the
    measured position where it ended, None when it could not be measured (never a success)."""
    names = execution.segments[0].joint_names
    if execution.kind == "trajectory":
        return messages.encode_trajectory_result(messages.TrajectoryExecutionResult(
            id=execution.id, outcome=outcome, error=error, joint_names=names, final_position=final, stamp=stamp))
    return messages.encode_pick_place_result(messages.PickPlaceResult(
        id=execution.id, outcome=outcome, error=error, segment=execution.segment,
        closed_on_object=execution.closed_on_object, joint_names=names, final_position=final,
        started=execution.started, stamp=max(stamp, execution.started)))
