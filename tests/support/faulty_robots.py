"""Faulty robots for the conformance kit's tests: ``Hardware`` wrappers around a real robot (the
simulation's ``MujocoHardware``), each with one fault labs meet in bring-up, served by the real
``Bridge``. Built on the public ``Hardware`` interface only: everything not faulty is delegated.

* ``StopsShort``: each trajectory stops short of its goal (it runs a copy shrunk toward its first
  point) and is reported as succeeded.
* ``RunsFast``: each trajectory runs faster than its timing (a time-scaling bug).
* ``LaggingCamera``: frames show the scene from ``lag_s`` before (USB camera buffering); stamped
  with the newest stamp and joint state (``restamp``), or with their own (a camera that delivers
  late but stamps honestly).
* ``DeadGripper``: the gripper acknowledges every command and never moves.
"""

from __future__ import annotations

import collections
import threading
import time

from lfp_baxter.core.types import GripperCommand, JointTrajectory
from lfp_baxter.drivers.hardware import CameraFrame, Hardware, PickPlaceMotion

__all__ = ["DeadGripper", "Delegating", "LaggingCamera", "RunsFast", "StopsShort"]


class Delegating(Hardware):
    """``inner``, unchanged: the base the faults override. It serves no simulation queries (a
    real robot has none) and leaves ``inner`` open when closed (whoever made it closes it)."""

    def __init__(self, inner: Hardware) -> None:
        self.inner = inner

    @property
    def robot(self):
        return self.inner.robot

    @property
    def arm_joint_names(self):
        return self.inner.arm_joint_names

    @property
    def limits(self):
        return self.inner.limits

    @property
    def start_tolerance_rad(self) -> float:
        return self.inner.start_tolerance_rad

    def open(self) -> None:
        self.inner.open()

    def joint_state(self):
        return self.inner.joint_state()

    def clock(self) -> float:
        return self.inner.clock()

    def camera_frame(self) -> CameraFrame:
        return self.inner.camera_frame()

    def fault(self):
        return self.inner.fault()

    def follow(self, trajectory, keep_going=None) -> bool:
        return self.inner.follow(trajectory, keep_going)

    def gripper(self, command: GripperCommand) -> bool:
        return self.inner.gripper(command)

    def stop(self) -> None:
        self.inner.stop()

    def pick_place(self, motion, keep_going=None):
        return self.inner.pick_place(motion, keep_going)

    def settle(self) -> None:
        self.inner.settle()

    def recover(self, rest_position=None) -> None:
        self.inner.recover(rest_position)

    def describe(self) -> dict:
        return {"backend": type(self).__name__, "inner": self.inner.describe()}


class StopsShort(Delegating):
    """Runs each trajectory ``fraction`` of the way from its first point to each of its points,
    and says it succeeded; a pick_place's segments each in turn, the gripper between them."""

    def __init__(self, inner: Hardware, fraction: float = 0.5) -> None:
        super().__init__(inner)
        self.fraction = fraction

    def follow(self, trajectory, keep_going=None) -> bool:
        f, start = self.fraction, trajectory.positions[0]
        short = JointTrajectory(trajectory.joint_names, trajectory.times, start + f * (trajectory.positions - start),
                                f * trajectory.velocities, f * trajectory.accelerations)
        self.inner.follow(short, keep_going)
        return True

    def pick_place(self, motion, keep_going=None):
        return Hardware.pick_place(self, motion, keep_going)  # follow (short) and gripper in turn


class RunsFast(Delegating):
    """Runs each trajectory (and pick_place) ``speedup`` times faster than its timing."""

    def __init__(self, inner: Hardware, speedup: float = 2.0) -> None:
        super().__init__(inner)
        self.speedup = speedup

    def _faster(self, trajectory: JointTrajectory) -> JointTrajectory:
        k = self.speedup
        return JointTrajectory(trajectory.joint_names, trajectory.times / k, trajectory.positions,
                               trajectory.velocities * k, trajectory.accelerations * k * k)

    def follow(self, trajectory, keep_going=None) -> bool:
        return self.inner.follow(self._faster(trajectory), keep_going)

    def pick_place(self, motion, keep_going=None):
        k = self.speedup
        return self.inner.pick_place(PickPlaceMotion(self._faster(motion.trajectory), motion.grasp_time / k,
                                                     motion.release_time / k), keep_going)


class LaggingCamera(Delegating):
    """Each frame shows the scene the camera saw ``lag_s`` (wall clock) earlier: the frames it was
    asked for are kept, and the newest at least ``lag_s`` old is served. ``restamp``: with the
    newest frame's stamp and joint state (a camera buffer the driver stamps on reading); else with
    its own (a camera that delivers late)."""

    def __init__(self, inner: Hardware, lag_s: float = 0.6, restamp: bool = True) -> None:
        super().__init__(inner)
        self.lag_s, self.restamp = lag_s, restamp
        self._taken: collections.deque[tuple[float, CameraFrame]] = collections.deque(maxlen=500)
        self._lock = threading.Lock()

    def camera_frame(self) -> CameraFrame:
        newest, now = self.inner.camera_frame(), time.monotonic()
        with self._lock:
            self._taken.append((now, newest))
            while len(self._taken) > 1 and self._taken[1][0] <= now - self.lag_s:
                self._taken.popleft()  # the oldest is no longer the one to show
            _, shown = self._taken[0]
        if not self.restamp:
            return shown
        return CameraFrame(shown.image, newest.stamp, newest.joint_state, key=None)


class DeadGripper(Delegating):
    """The gripper acknowledges every command (holding nothing) and never moves; a pick_place is
    its segments followed in turn with that gripper between them."""

    def gripper(self, command: GripperCommand) -> bool:
        return False

    def pick_place(self, motion, keep_going=None):
        return Hardware.pick_place(self, motion, keep_going)

