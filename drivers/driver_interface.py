"""The driver interface: the robot as the learning side and every tool drive it, whatever is below.

It has one implementation, the controller ``lfp_baxter.drivers.grid_arm.driver.GridArmDriver``,
over one hardware interface (``lfp_baxter.drivers.hardware.Hardware``): the simulation
(``MujocoSimDriver``) and the Zenoh client (``ZenohDriver``) are that controller over their
hardware. Modelled on LeRobot's ``Robot`` (connect / observe / act / disconnect, used as a context manager)
and ros2_control's split into *state* (``read_joint_state``, ``observe``) and *command*
(``send_joint_trajectory``, ``command_gripper``, ``stop``) interfaces with explicit lifecycle
states. A failed read or command puts the driver in ``ERROR``: it refuses everything but
``close`` instead of carrying on with a robot in an unknown state.

The learning side only needs ``observe``, ``perform`` and ``reset_puck``.
"""

from __future__ import annotations

import enum
from abc import ABC, abstractmethod
from typing import TYPE_CHECKING

import numpy as np

from lfp_baxter.core.errors import CommandRefusedError, DriverError, NotConnectedError
from lfp_baxter.core.types import (
    ActionOutcome,
    EmptyScene,
    GripperCommand,
    JointState,
    JointTrajectory,
    Observation,
)
from lfp_baxter.core.grid import GRID, Action, Cell
from lfp_baxter.core.robot import Demonstrator

if TYPE_CHECKING:  # a recorder is optional; rerun is imported only by whoever attaches one
    from lfp_baxter.core.recording import RobotRecorder


class Lifecycle(str, enum.Enum):
    CONFIGURED = "configured"  # built from its config, not yet talking to the robot
    ACTIVE = "active"  # connected, accepting commands
    ERROR = "error"  # a read or command failed; only close() is allowed
    CLOSED = "closed"


class RobotDriver(ABC):
    """A Baxter (or a stand-in) behind the table-top grid.

    Subclasses implement the ``_``-prefixed hooks; the public methods check the lifecycle and the
    input first, and move the driver to ``ERROR`` when a hook raises a ``DriverError``.
    """

    grid = GRID

    def __init__(self) -> None:
        self._state = Lifecycle.CONFIGURED
        self._error: BaseException | None = None
        self._recorder: RobotRecorder | None = None

    # -- lifecycle ---------------------------------------------------------------------------
    @property
    def state(self) -> Lifecycle:
        return self._state

    @property
    def last_error(self) -> BaseException | None:
        return self._error

    def connect(self) -> "RobotDriver":
        if self._state is Lifecycle.ACTIVE:
            return self
        if self._state is not Lifecycle.CONFIGURED:
            raise NotConnectedError(f"cannot connect a driver that is {self._state.value}")
        try:
            self._guarded(self._connect)
        except BaseException:
            # A failed connect releases whatever it had opened (a live Zenoh session, for one,
            # keeps the process from exiting), and leaves the driver CLOSED.
            self.close()
            raise
        self._state = Lifecycle.ACTIVE
        if self._recorder is not None:
            self._log_setup()
        return self

    def close(self) -> None:
        if self._state is Lifecycle.CLOSED:
            return
        try:
            self._close()
        finally:
            self._state = Lifecycle.CLOSED

    def __enter__(self) -> "RobotDriver":
        return self.connect()

    def __exit__(self, *exc) -> None:
        self.close()

    def recover(self) -> None:
        """Back from ERROR to ACTIVE once the fault is dealt with (the backend's ``_recover``:
        the sim puts its arm back at rest, a remote robot waits for its bridge to answer).
        Raises the backend's error if it cannot; a driver that is not in ERROR is left alone."""
        if self._state is Lifecycle.ACTIVE:
            return
        if self._state is not Lifecycle.ERROR:
            raise NotConnectedError(f"recover() is for a driver in error, this one is {self._state.value}")
        self._recover()
        self._state, self._error = Lifecycle.ACTIVE, None

    def _recover(self) -> None:
        raise NotConnectedError(f"{type(self).__name__} cannot recover from an error ({self._error}); "
                                "close it and connect again")

    def _require_active(self) -> None:
        if self._state is not Lifecycle.ACTIVE:
            reason = f" ({self._error})" if self._state is Lifecycle.ERROR and self._error else ""
            raise NotConnectedError(f"driver is {self._state.value}, not active{reason}")

    def _guarded(self, hook, *args):
        try:
            return hook(*args)
        except DriverError as error:
            # Input refusals leave the robot as it was; anything else is a fault.
            if not isinstance(error, CommandRefusedError):
                self._state = Lifecycle.ERROR
                self._error = error
            raise

    def _call(self, hook, *args):
        self._require_active()
        return self._guarded(hook, *args)

    # -- the learning side's interface ---------------------------------------------------------
    def observe(self) -> Observation:
        """The overhead image (robot arm removed), its capture time and the joint state."""
        observation = self._call(self._observe)
        if self._recorder is not None:
            self._recorder.log_observation(observation)
        return observation

    def perform(self, action: Action | str) -> ActionOutcome:
        """Move the puck one cell with the arm. A move off the grid is blocked: nothing moves.

        Closed through the camera (``lfp_baxter.drivers.grid_arm.closed_loop``): the puck is located in the image,
        picked where it is seen and located again; ``ActionOutcome.cell`` is the cell the camera
        sees it in afterwards, with the seen position and its error in the detail."""
        self._require_active()
        try:
            parsed = Action.parse(action)
        except ValueError as error:
            raise CommandRefusedError(str(error)) from None
        try:
            outcome = self._guarded(self._perform, parsed)
        except DriverError as error:
            if self._recorder is not None:  # what went wrong belongs in the recording too
                self._recorder.log_event(f"{parsed.value} failed: {type(error).__name__}: {error}", warn=True)
            raise
        if self._recorder is not None:
            self._recorder.log_outcome(outcome, self._clock())
            self._log_true_puck()
        return outcome

    def reset_puck(self, cell: Cell) -> None:
        """Put the puck at ``cell`` (the sim places it; a real robot carries it there)."""
        self._require_active()
        try:
            self.grid.require(cell)
        except (TypeError, ValueError) as error:
            raise CommandRefusedError(str(error)) from None
        self._guarded(self._reset_puck, cell)
        if self._recorder is not None:
            self._recorder.log_reset(cell, self._clock())
            self._recorder.log_joint_state(self._call(self._read_joint_state))
            self._log_true_puck()

    @property
    @abstractmethod
    def puck_cell(self) -> Cell:
        """The cell the camera last saw the puck in (after the last action), or where it was reset."""

    def describe(self) -> dict:
        """What produced the data: backend, mode and camera (stored with recorded episodes)."""
        return {"backend": type(self).__name__}

    def background(self) -> np.ndarray:
        """The empty scene as this robot's images show it (undistorted, H x W x 3 uint8): what it
        measured of its room when its camera was calibrated (arm removal's background). The
        learning side maps its views into the training room's light with it (``lfp_baxter.lfp.observation.room_light``)."""
        self._require_active()
        calibration = getattr(self, "calibration", None)
        if calibration is None:
            raise DriverError(f"{type(self).__name__} has no calibrated camera, so no background of its room "
                              f"(run lfp calibrate and pass --calibration)")
        # OpenCV's, and a bridge's workstation has none: its `lfp bridge-check` imports this module.
        from lfp_baxter.calibration.camera.table_view import undistort

        return undistort(calibration.info, calibration.background)

    def capture_empty_scene(self) -> EmptyScene:
        """Move the arm clear of the camera's view and capture the empty workspace, for camera
        calibration and as arm removal's background. A real robot's operator clears the table
        first; the simulation takes the puck away and puts it back afterwards."""
        return self._call(self._capture_empty_scene)

    def _capture_empty_scene(self) -> EmptyScene:
        raise DriverError(f"{type(self).__name__} cannot capture the empty scene")

    def human_demonstrator(self) -> Demonstrator:
        """The human demonstrator seen by this robot's camera, where the backend has one."""
        raise DriverError(f"{type(self).__name__} has no human demonstrator")

    # -- recording (core/recording/) ---------------------------------------------------------
    def attach_recorder(self, recorder: RobotRecorder | None) -> None:
        """Log what this driver sees and does into ``recorder`` (None: stop recording).

        The robot model, the table and the calibrated camera are logged once (at connect, or now
        if already connected); then every observation, reset and action, the arm's motion over
        the driver's clock, and the puck's true position where the backend knows it.
        """
        self._recorder = recorder
        if recorder is not None and self._state is Lifecycle.ACTIVE:
            self._log_setup()

    @property
    def recorder(self) -> RobotRecorder | None:
        return self._recorder

    def _log_setup(self) -> None:
        urdf, workspace, calibration, arm_joints = self._recording_scene()
        if urdf is not None:
            self._recorder.log_setup(urdf, workspace, calibration, arm_joints)

    def _recording_scene(self):
        """(robot URDF, workspace, camera calibration, the arm's joints) for a recording's static
        scene; None where unknown."""
        return None, None, None, None

    def _clock(self) -> float:
        """Now, on the clock the driver stamps its states with."""
        return self._call(self._read_joint_state).stamp

    def _log_true_puck(self) -> None:
        truth = self._true_puck()
        if truth is not None:
            self._recorder.log_true_puck(*truth)

    def _true_puck(self):
        """(position, cell, stamp, radius, height) of the real puck, where the backend knows it."""
        return None

    # -- what a real Baxter needs --------------------------------------------------------------
    def read_joint_state(self) -> JointState:
        return self._call(self._read_joint_state)

    def send_joint_trajectory(self, trajectory: JointTrajectory) -> None:
        """Execute a timed trajectory of the arm's joints; returns when it has finished."""
        self._call(self._send_joint_trajectory, trajectory)

    def command_gripper(self, command: GripperCommand) -> None:
        self._call(self._command_gripper, command)

    def stop(self) -> None:
        """Stop the arm and hold position. Allowed in ERROR too: stopping is always safe."""
        if self._state in (Lifecycle.ACTIVE, Lifecycle.ERROR):
            self._stop()

    # -- hooks ---------------------------------------------------------------------------------
    @abstractmethod
    def _connect(self) -> None: ...

    @abstractmethod
    def _close(self) -> None: ...

    @abstractmethod
    def _observe(self) -> Observation: ...

    @abstractmethod
    def _perform(self, action: Action) -> ActionOutcome: ...

    @abstractmethod
    def _reset_puck(self, cell: Cell) -> None: ...

    @abstractmethod
    def _read_joint_state(self) -> JointState: ...

    @abstractmethod
    def _send_joint_trajectory(self, trajectory: JointTrajectory) -> None: ...

    @abstractmethod
    def _command_gripper(self, command: GripperCommand) -> None: ...

    @abstractmethod
    def _stop(self) -> None: ...
