"""The hardware interface: what a robot offers the controllers above it, and nothing more.

As ros2_control keeps a robot's hardware interface (state and command) apart from the
controllers that use it, this stack keeps what differs between robots here and everything that
does not in one driver on top (``lfp_baxter.drivers.grid_arm.driver.GridArmDriver``: the closed loop, the
locator, arm removal, planning, the retract cache). A new robot implements ``Hardware`` and gets
the rest; ``lfp_baxter.drivers.zenoh_remote.bridge.server.Bridge(hardware)`` serves any hardware over Zenoh.

==========================  ===================================  ======================================
Hardware                    simulation (``MujocoHardware``)      real Baxter (ROS)
==========================  ===================================  ======================================
``joint_state()``           the physics' joints, sim time        the latest ``/robot/joint_states``
``camera_frame()``          an offscreen render                  the latest ``sensor_msgs/Image``
``follow(traj, keep_going)``  servos tracking it in physics      a FollowJointTrajectory goal, cancelled
                                                                 when ``keep_going()`` says False
``gripper(command)``        fingers; holding: the puck welded    the electric gripper's command topic;
                                                                 holding: its ``gripping`` flag
``pick_place(motion, ...)``  one tracked motion, the fingers     ``follow`` and ``gripper`` in turn
                            acting at its grasp and release      (the default implementation)
``stop()``                  servos to the measured position      cancel the goal, hold the position
``clock()``                 simulated time                       ROS time
``fault()``                 a failed physics command             disabled, e-stop, ``/robot/state`` error
                            (the operator's)                     (the operator's); stale states (transient)
``limits``                  the URDF's                           the URDF's
``reset_puck``,             place the puck (and the arm);        none: the driver carries the puck,
``empty_scene``             render the empty table               an operator clears the table
==========================  ===================================  ======================================

The right-hand column is what ``lfp_baxter.drivers.baxter_ros.hardware.BaxterRosHardware`` does
(the stand-in that plays a Baxter on a ROS master offers ``reset_puck`` and ``empty_scene``
besides: ``lfp_baxter.drivers.baxter_ros.stand_in.extras``).
``ZenohHardware`` is this interface over the wire: a client of a bridge that serves some other
``Hardware``. Threads: a bridge calls these from several threads at once; an implementation
makes itself safe. Every method but ``follow`` and ``pick_place`` returns within about a second
or raises ``lfp_baxter.core.errors.DriverError``.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from lfp_baxter.core.errors import DriverError
from lfp_baxter.core.types import GripperCommand, JointState, JointTrajectory
from lfp_baxter.robots.description import RobotDescription, load_robot

if TYPE_CHECKING:
    from lfp_baxter.core.grid import Cell
    from lfp_baxter.core.recording import RobotRecorder
    from lfp_baxter.core.types import EmptyScene
    from lfp_baxter.drivers.grid_arm.motion.joint_planning import JointLimits

__all__ = ["FAULT_KINDS", "CameraFrame", "Fault", "Hardware", "KeepGoing", "PickPlaceMotion", "PickPlaceReport",
           "as_fault", "failed_in_segment"]

#: Asked at least every 20 ms while the arm moves; False: stop and hold where it is.
KeepGoing = Callable[[], bool]

#: What a fault needs to pass: nothing ("transient": its cause goes away by itself and the robot
#: side clears it then) or a person at the robot ("operator").
FAULT_KINDS = ("transient", "operator")


class Fault(str):
    """What ``Hardware.fault()`` returns: why the robot cannot be commanded (it is that text, a
    ``str``) and its ``kind``, one of ``FAULT_KINDS``. "transient": a topic that stopped and comes
    back, a stale state, a camera that paused; "operator": an e-stop, an error the robot reports,
    a disabled robot, its text saying what to do. A plain ``str`` from ``fault()`` (a hardware
    that does not say) reads as "operator", what every fault meant before faults had kinds."""

    kind: str

    def __new__(cls, reason: str, kind: str = "operator") -> Fault:
        if kind not in FAULT_KINDS:
            raise ValueError(f"a fault's kind is one of {', '.join(FAULT_KINDS)}, got {kind!r}")
        if not reason:
            raise ValueError("a fault must say why")
        fault = super().__new__(cls, reason)
        fault.kind = kind
        return fault

    @classmethod
    def transient(cls, reason: str) -> Fault:
        """A fault that passes by itself once its cause is gone."""
        return cls(reason, "transient")

    @classmethod
    def operator(cls, reason: str) -> Fault:
        """A fault that needs a person at the robot; ``reason`` says what to do."""
        return cls(reason, "operator")

    def __reduce__(self):
        return type(self), (str(self), self.kind)


def as_fault(reason: str | None) -> Fault | None:
    """``Hardware.fault()``'s answer as a ``Fault`` (a plain ``str``: one that needs the operator)."""
    if not reason:
        return None
    return reason if isinstance(reason, Fault) else Fault.operator(reason)


@dataclass(frozen=True)
class CameraFrame:
    """One camera frame as the camera gives it (the robot in view), stamped on the hardware's
    clock with the joint state it was taken at (arm removal masks the arm where it was then).

    ``key``: frames with equal keys show the same scene (the hardware has nothing new to show),
    so whatever was made of one may be reused for the other; None: never the same.
    """

    image: np.ndarray
    stamp: float
    joint_state: JointState
    key: object | None = None


@dataclass(frozen=True)
class PickPlaceMotion:
    """A pick-and-place as one timed motion: the gripper closes at ``grasp_time`` and opens at
    ``release_time`` (trajectory time), both inside dwells where the arm is at rest."""

    trajectory: JointTrajectory
    grasp_time: float
    release_time: float

    def __post_init__(self) -> None:
        if not 0.0 < self.grasp_time < self.release_time < self.trajectory.duration:
            raise ValueError(f"grasp ({self.grasp_time}) and release ({self.release_time}) must lie inside the "
                             f"motion's {self.trajectory.duration:.3f} s, grasp first")

    @property
    def duration(self) -> float:
        return self.trajectory.duration

    def segments(self) -> tuple[JointTrajectory, JointTrajectory, JointTrajectory]:
        """The motion cut where the gripper acts: to the grasp, the carry, the retract; each timed
        from 0 and at rest at both ends (the protocol's pick_place carries these)."""
        traj, cuts = self.trajectory, (0.0, self.grasp_time, self.release_time, self.trajectory.duration)
        zero = np.zeros(len(traj.joint_names))
        pieces = []
        for t0, t1 in zip(cuts[:-1], cuts[1:]):
            inside = (traj.times > t0 + 1e-9) & (traj.times < t1 - 1e-9)
            pieces.append(JointTrajectory(
                traj.joint_names, np.concatenate([[t0], traj.times[inside], [t1]]) - t0,
                np.vstack([traj.sample(t0), traj.positions[inside], traj.sample(t1)]),
                np.vstack([zero, traj.velocities[inside], zero]),
                np.vstack([zero, traj.accelerations[inside], zero])))
        return tuple(pieces)

    @classmethod
    def from_segments(cls, segments) -> PickPlaceMotion:
        """The motion three segments (to the grasp, carry, retract) make, joined end to end."""
        if len(segments) != 3:
            raise ValueError(f"a pick_place has 3 segments, got {len(segments)}")
        times, offset = [segments[0].times], segments[0].duration
        for segment in segments[1:]:
            times.append(segment.times[1:] + offset)
            offset += segment.duration

        def joined(name):
            first, *rest = (getattr(s, name) for s in segments)
            return np.vstack([first, *(r[1:] for r in rest)])

        trajectory = JointTrajectory(segments[0].joint_names, np.concatenate(times), joined("positions"),
                                     joined("velocities"), joined("accelerations"))
        return cls(trajectory, grasp_time=segments[0].duration,
                   release_time=segments[0].duration + segments[1].duration)


@dataclass(frozen=True)
class PickPlaceReport:
    """How a pick_place ended: ``completed`` False when ``keep_going`` stopped it in
    ``segment`` (1 to the grasp, 2 carry, 3 retract); whether the gripper closed on something
    (None: it never closed); how long it ran, on the hardware's clock."""

    completed: bool
    segment: int
    closed_on_object: bool | None
    duration_s: float


def failed_in_segment(error: DriverError, segment: int, closed_on_object: bool | None) -> DriverError:
    """``error``, marked with the pick_place segment it happened in (1 to the grasp, 2 carry, 3
    retract) and whether the gripper had closed on something (None: never closed), for the
    result to report; its class is kept (a lost connection stays one)."""
    if getattr(error, "segment", None) is None:
        error.segment, error.closed_on_object = segment, closed_on_object
    return error


class Hardware(ABC):
    """A robot's joints, gripper and camera. See the module's docstring for the mapping."""

    #: How far (rad) a trajectory's first point may be from the measured position.
    start_tolerance_rad: float = 0.02
    #: Where the hardware logs what it executes (its arm's motion); set by whoever records.
    recorder: RobotRecorder | None = None

    # -- what the robot is ---------------------------------------------------------------------
    @property
    def robot(self) -> RobotDescription:
        """The robot of the catalogue (``robots/<name>/robot.toml``) this hardware is: what the
        driver above plans, removes from images and retracts with. Known once ``open`` returned
        (a remote robot says it then); Baxter unless the hardware says otherwise."""
        return load_robot()

    @property
    @abstractmethod
    def arm_joint_names(self) -> tuple[str, ...]:
        """The commanded arm's joints, in the order trajectories list them."""

    @property
    @abstractmethod
    def limits(self) -> JointLimits:
        """The arm's own joint limits: what a bridge's safety check holds commands to."""

    # -- lifecycle -----------------------------------------------------------------------------
    def open(self) -> None:
        """Start talking to the robot; called once before anything else."""

    def close(self) -> None:
        """Release everything; never raises."""

    # -- state ---------------------------------------------------------------------------------
    @abstractmethod
    def joint_state(self) -> JointState:
        """The latest measured state: at least the arm's joints; stamp on ``clock()``."""

    @abstractmethod
    def clock(self) -> float:
        """The hardware's clock, seconds. Every stamp comes from it."""

    @abstractmethod
    def camera_frame(self) -> CameraFrame:
        """The camera's latest frame (H x W x 3 uint8 RGB, the robot in view)."""

    @abstractmethod
    def fault(self) -> Fault | str | None:
        """Why the robot cannot be commanded (disabled, e-stop, a failed command, a stale state),
        or None: a ``Fault`` saying whether it passes by itself (a plain ``str``: it needs the
        operator)."""

    # -- commands ------------------------------------------------------------------------------
    @abstractmethod
    def follow(self, trajectory: JointTrajectory, keep_going: KeepGoing | None = None) -> bool:
        """Execute ``trajectory`` (already checked) from now. With ``keep_going``, ask it at
        least every 20 ms; when it says False, hold the arm where it is and return False. True
        when the whole trajectory ran; ``DriverError`` when it failed."""

    @abstractmethod
    def gripper(self, command: GripperCommand) -> bool:
        """Move the fingers (0 closed, 1 open); return once they have; True if they hold something."""

    @abstractmethod
    def stop(self) -> None:
        """Hold the arm where it is now. Allowed in every state."""

    def pick_place(self, motion: PickPlaceMotion, keep_going: KeepGoing | None = None) -> PickPlaceReport:
        """Execute ``motion``: to the grasp, close the gripper, carry, open it, retract.

        By default its three segments are followed in turn with the gripper between them; a
        robot that can run the whole motion at once (the simulation) overrides this."""
        keep = keep_going or (lambda: True)
        started, closed = self.clock(), None
        for number, segment in enumerate(motion.segments(), start=1):
            try:
                if number > 1:
                    jump = float(np.abs(self.arm_position() - segment.positions[0]).max())
                    if jump > self.start_tolerance_rad:
                        raise DriverError(f"the arm ended segment {number - 1} {jump:.4f} rad from where segment "
                                          f"{number} starts (at most {self.start_tolerance_rad:g} rad)")
                if not self.follow(segment, keep_going):
                    return PickPlaceReport(False, number, closed, self.clock() - started)
            except DriverError as error:
                raise failed_in_segment(error, number, closed)
            if number < 3:
                if not keep():
                    return PickPlaceReport(False, number, closed, self.clock() - started)
                try:
                    holding = self.gripper(GripperCommand(0.0 if number == 1 else 1.0))
                except DriverError as error:
                    raise failed_in_segment(DriverError(f"gripper {'close' if number == 1 else 'open'}: {error}"),
                                            number, closed) from None
                if number == 1:
                    closed = bool(holding)
        return PickPlaceReport(True, 3, closed, self.clock() - started)

    def settle(self) -> None:
        """Return once the arm (and what it moved) is at rest after a motion. Real hardware is
        at rest when its goal has completed; a simulation steps its physics until it is."""

    def recover(self, rest_position: np.ndarray | None = None) -> None:
        """Clear a fault once it has been dealt with, or raise ``DriverError`` saying why not.
        ``rest_position``: where the driver wants the arm (a simulation puts it there at once);
        a real robot is recovered by its operator, so by default this only checks."""
        reason = self.fault()
        if reason:
            raise DriverError(f"the robot is still in fault: {reason}")

    def robot_urdf(self) -> Path | None:
        """The robot's URDF for a recording's 3-D view (None: none is logged)."""
        return None

    def describe(self) -> dict:
        """What the hardware is, for the data it produces (stored with recorded episodes)."""
        return {"backend": type(self).__name__}

    # -- derived -------------------------------------------------------------------------------
    def arm_position(self) -> np.ndarray:
        """The arm's measured joint positions, in ``arm_joint_names`` order."""
        return self.joint_state().select(self.arm_joint_names)

    def serves(self, name: str) -> bool:
        """Does this hardware offer the optional ``name`` (``reset_puck``, ``empty_scene``)?"""
        return callable(getattr(self, name, None))

    if TYPE_CHECKING:  # the optional methods, simulation only
        def reset_puck(self, cell: Cell, arm_position: np.ndarray | None = None) -> None:
            """The puck at rest in ``cell``, the gripper open; the arm set at ``arm_position``
            (None: left where it is)."""

        def empty_scene(self) -> EmptyScene:
            """The grid image and background with the arm clear and the table empty, the scene
            put back afterwards."""


def check_positive(name: str, value, allow_zero: bool = False) -> float:
    """``value`` as a float if it is a finite number > 0 (>= 0 with ``allow_zero``); else ValueError."""
    if not (isinstance(value, (int, float)) and math.isfinite(value) and (value >= 0 if allow_zero else value > 0)):
        raise ValueError(f"{name} must be a {'non-negative' if allow_zero else 'positive'} number, got {value!r}")
    return float(value)
