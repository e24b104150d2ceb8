"""The robot side of a bridge: the small interface ``Bridge`` serves over Zenoh.

``drivers.zenoh_remote.bridge.Bridge`` holds everything of docs/zenoh_protocol.md that is the
same for every robot: keys, messages, the safety check, the watchdog, states, one execution at a
time, one reply per query. What it needs from the robot is this interface. The simulation
implements it (``drivers.zenoh_remote.sim_robot_side.SimRobotSide``); a Baxter bridge implements
it with ROS and reuses the rest unchanged:

==========================  =========================================  ==========================================
RobotSide                   simulation (``SimRobotSide``)              real Baxter (ROS)
==========================  =========================================  ==========================================
``joint_state()``           ``driver.read_joint_state()``              the latest ``/robot/joint_states`` message
                                                                       (the bridge publishes it at 50 Hz)
``follow(traj, keep_going)``  ``driver.follow`` in 20 ms chunks of       a FollowJointTrajectory goal (the right
                            simulated time                             limb's joint trajectory action server);
                                                                       poll ``keep_going()`` every ~20 ms and
                                                                       cancel the goal when it says False
``gripper(command)``        ``driver.command_gripper``; holding: the   the electric gripper's command topic
                            puck welded to the fingers                 (``/robot/end_effector/right_gripper/
                                                                       command``); holding: its state's
                                                                       ``gripping`` flag
``camera_frame()``          ``driver.render("camera")`` on the GL      the latest ``sensor_msgs/Image`` (rgb8)
                            thread
``stop()``                  servos to the measured position            cancel the goal, command the measured
                                                                       position
``clock()``                 simulated time, ``driver.data.time``       ROS time
``fault()``                 the driver in ERROR (a failed sim          robot disabled, e-stop pressed, a ROS
                            command)                                   error (``/robot/state``)
``limits``                  the URDF's, as the planner's               the URDF's position and velocity limits
``reset_puck(cell)``,       ``driver.reset_puck``,                     not implemented: a real bridge has none,
``empty_scene()``           ``driver.capture_empty_scene``             and the bridge does not declare them
==========================  =========================================  ==========================================

Threads: the bridge calls these methods from several threads at once (Zenoh's handlers, its
state publisher, one executor); an implementation makes itself safe (the simulation: one lock).
Every method but ``follow`` returns within about a second or raises. Failures are exceptions:
``core.errors.DriverError`` (the bridge reports ``str(error)``); anything else the bridge
treats as a bug, reports and keeps serving.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from core.types import GripperCommand, JointState, JointTrajectory

if TYPE_CHECKING:  # a JointLimits, or anything with its names, lower, upper, velocity, check_positions
    from drivers.motion.trajectory import JointLimits
    from core.recording import RobotRecorder
    from core.types import EmptyScene
    from core.grid import Cell


class RobotSide(ABC):
    """What a bridge needs from its robot. Subclass it; see the module's docstring for the mapping.

    ``reset_puck(cell)`` and ``empty_scene() -> EmptyScene`` are optional (simulation only):
    define them and the bridge serves ``sim/reset_puck`` and ``sim/empty_scene``; leave them out
    and it declares neither.
    """

    #: §8.8: how far (rad) a trajectory's first point may be from the measured position.
    start_tolerance_rad: float = 0.02

    # -- what the robot is ---------------------------------------------------------------------
    @property
    @abstractmethod
    def arm_joint_names(self) -> tuple[str, ...]:
        """The commanded arm's joints, in the order trajectories list them (Baxter: right_s0 ... right_w2)."""

    @property
    @abstractmethod
    def limits(self) -> JointLimits:
        """The arm's own joint limits (never the client's): the safety check uses these."""

    # -- streams -------------------------------------------------------------------------------
    @abstractmethod
    def joint_state(self) -> JointState:
        """The latest measured state: at least the arm's joints; stamp on ``clock()``."""

    @abstractmethod
    def clock(self) -> float:
        """The bridge's clock, seconds (ROS time; the simulation's time). Every stamp comes from it."""

    @abstractmethod
    def camera_frame(self) -> tuple[np.ndarray, float]:
        """The latest camera frame as H x W x 3 uint8 RGB, and its capture stamp on ``clock()``."""

    # -- commands ------------------------------------------------------------------------------
    @abstractmethod
    def follow(self, trajectory: JointTrajectory, keep_going: Callable[[], bool]) -> bool:
        """Execute ``trajectory`` (already checked by the bridge) from now, on the robot's clock.

        Call ``keep_going()`` at least every 20 ms; when it returns False, stop and hold the arm
        where it is and return False. Return True when the whole trajectory ran; raise
        ``DriverError`` when it failed (tracking error, the robot aborted the goal).
        """

    @abstractmethod
    def gripper(self, command: GripperCommand) -> bool:
        """Move the fingers (0 closed, 1 open) and return once they have; True if they hold something."""

    @abstractmethod
    def stop(self) -> None:
        """Hold the arm where it is now (command the measured position). Allowed in every state."""

    @abstractmethod
    def fault(self) -> str | None:
        """Why the robot cannot be commanded (disabled, e-stop, robot error), or None when it can."""

    # -- lifecycle hooks (optional) ------------------------------------------------------------
    def open(self, recorder: RobotRecorder | None = None) -> None:
        """Called by ``Bridge.start()`` before anything is served, from the thread that starts it."""

    def close(self) -> None:
        """Called by ``Bridge.close()`` once nothing is served any more."""

    # -- derived -------------------------------------------------------------------------------
    def arm_position(self) -> np.ndarray:
        """The arm's measured joint positions, in ``arm_joint_names`` order."""
        return self.joint_state().select(self.arm_joint_names)

    def serves(self, name: str) -> bool:
        """Does this robot side implement the optional method ``name`` (reset_puck, empty_scene)?"""
        return callable(getattr(self, name, None))

    if TYPE_CHECKING:  # the optional methods' signatures, for readers and type checkers
        def reset_puck(self, cell: Cell) -> None: ...
        def empty_scene(self) -> EmptyScene: ...
