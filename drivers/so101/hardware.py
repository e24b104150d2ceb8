"""``So101Hardware``: the SO-101 over its servo bus as a ``lfp_baxter.drivers.hardware.Hardware``.

==========================  ===========================================================================
Hardware                    SO-101 (six STS3215 servos, ``ServoBus`` over the vendor's SDK)
==========================  ===========================================================================
``joint_state()``           one sync read of the six servos' Present_Position/Velocity, through the
                            calibration to radians; stamped on the host's monotonic clock
``follow(traj, keep)``      the trajectory's points sync-written as goals every ``1 / rate_hz`` (50 Hz),
                            the servos read back after each write (``goal_stream``); held where it
                            is when ``keep()`` says False or ``stop()`` is called
``gripper(command)``        the jaw servo's goal, the robot's open or closed angle; holding: the jaw
                            stopped short of its closed goal (closed on something)
``pick_place(motion)``      one stream of the whole motion, the jaw's goal changed in the same sync
                            write at the grasp and the release times
``stop()``                  every arm servo's goal set to its present position
``fault()``                 a servo that does not answer (transient: clears at the next good read);
                            an error a servo reports (overload, overheat...) or a servo that did not
                            follow (operator: latched until ``recover()``)
``camera_frame()``          the newest frame of a ``Camera`` (``drivers.cameras``: a USB camera)
``reset_puck``,             not served: an operator places the puck and clears the table
``empty_scene``
==========================  ===========================================================================

Torque is enabled at ``open()`` (each servo first given its present position, so it holds) and
disabled at ``close()``. Threads: one lock makes every bus transaction and the state around it
one at a time; a motion takes it tick by tick, so the bridge's state publisher gets in between.
"""

from __future__ import annotations

import logging
import threading
import time

import numpy as np

from lfp_baxter.core.errors import CommandRefusedError, DriverError, MotionError, RobotFaultError
from lfp_baxter.core.types import GripperCommand, JointState, JointTrajectory
from lfp_baxter.drivers.cameras.camera import Camera
from lfp_baxter.drivers.grid_arm.motion.joint_planning import JointLimits
from lfp_baxter.drivers.grid_arm.motion.limits import shipped_arm_joint_limits
from lfp_baxter.drivers.hardware import (CameraFrame, Fault, Hardware, KeepGoing, PickPlaceMotion, PickPlaceReport,
                                         check_positive, failed_in_segment)
from lfp_baxter.drivers.so101.bus_faults import ServoFault
from lfp_baxter.drivers.so101.calibration import ArmCalibration
from lfp_baxter.drivers.so101.goal_stream import GoalStream
from lfp_baxter.drivers.so101.servo_bus import ServoBus
from lfp_baxter.drivers.so101.sts3215 import ticks_to_radians
from lfp_baxter.robots.description import RobotDescription, load_robot

__all__ = ["DEFAULT_RATE_HZ", "So101Hardware"]

log = logging.getLogger(__name__)

#: Goals a second while a trajectory runs: the interface asks ``keep_going`` at least every 20 ms.
DEFAULT_RATE_HZ = 50.0
#: A jaw stopped this far short of its closed goal closed on something. The SO-101's closed goal is
#: 1 mm into each side of the puck (robots/so101/robot.toml): a jaw stalled on it stops about
#: 0.025 rad short; 0.015 rad (10 ticks) leaves room for the servo's backlash. Not measured on an arm.
HOLDING_MARGIN_RAD = 0.015
_CAMERA_MAX_AGE_MS = 500.0  # the protocol's frame age limit, as drivers.cameras.camera_override's


class So101Hardware(Hardware):
    """The SO-101 on the servo bus at ``port`` (``/dev/ttyACM0``; a stand-in's pty), its servos
    converted by ``calibration``, seeing through ``camera`` (None: ``camera_frame`` refuses).
    ``rate_hz``: goals a second while moving (>= 50); ``tracking_limit_rad``: how far a joint may
    be from the goal written one tick before; ``arrival_tolerance_rad``: how near the last point a
    motion must end, within ``settle_timeout_s``; ``gripper_timeout_s``: how long the jaw may take."""

    def __init__(self, port: str, calibration: ArmCalibration, camera: Camera | None = None,
                 rate_hz: float = DEFAULT_RATE_HZ, tracking_limit_rad: float = 0.2,
                 arrival_tolerance_rad: float = 0.015, settle_timeout_s: float = 1.0,
                 gripper_timeout_s: float = 1.0, bus_timeout_s: float = 0.2,
                 robot: RobotDescription | None = None) -> None:
        self._robot = robot or load_robot("so101")
        self.joint_names = tuple(self._robot.arm_joints) + tuple(self._robot.gripper_joints)
        names = {j.name for j in calibration.joints}
        missing = [j for j in self.joint_names if j not in names]
        if missing:
            raise ValueError(f"the calibration has no servo for joints {missing} (it has {sorted(names)})")
        if check_positive("rate_hz", rate_hz) < DEFAULT_RATE_HZ:
            raise ValueError(f"rate_hz must be >= {DEFAULT_RATE_HZ:g} (keep_going is asked every 20 ms), got {rate_hz}")
        self.port, self.calibration, self.camera = port, calibration, camera
        self.rate_hz = float(rate_hz)
        self.tracking_limit_rad = check_positive("tracking_limit_rad", tracking_limit_rad)
        self.arrival_tolerance_rad = check_positive("arrival_tolerance_rad", arrival_tolerance_rad)
        self.settle_timeout_s = check_positive("settle_timeout_s", settle_timeout_s)
        self.gripper_timeout_s = check_positive("gripper_timeout_s", gripper_timeout_s)
        self._joints = {name: calibration.joint(name) for name in self.joint_names}
        self._bus = ServoBus(port, {name: self._joints[name].servo_id for name in self.joint_names},
                             timeout_s=check_positive("bus_timeout_s", bus_timeout_s))
        self._limits = self._calibrated_limits()
        self._lock = threading.RLock()
        self._stop_requested = threading.Event()
        self._opened = False
        self._latched: Fault | None = None  # the operator's: until recover()
        self._transient: Fault | None = None  # until the next good read
        self._last_read: dict[str, float] | None = None

    # -- what the robot is ---------------------------------------------------------------------
    robot = property(lambda self: self._robot)

    @property
    def arm_joint_names(self) -> tuple[str, ...]:
        return self._robot.arm_joints

    @property
    def limits(self) -> JointLimits:
        """The URDF's limits (robots/so101/arm_limits.toml) narrowed to the calibrated ranges."""
        return self._limits

    def describe(self) -> dict:
        return {"backend": "so101", "robot": self._robot.name, "port": self.port, "rate_hz": self.rate_hz,
                **({"camera_source": self.camera.describe()} if self.camera is not None else {})}

    # -- lifecycle -----------------------------------------------------------------------------
    def open(self) -> None:
        with self._lock:
            if self._opened:
                return
            self._bus.open()
            try:
                self._bus.enable_torque()
                self._read()
            except BaseException:
                self._bus.close()
                raise
            self._opened = True

    def close(self) -> None:
        self._stop_requested.set()
        with self._lock:
            if self._opened:
                try:
                    self._bus.disable_torque()
                except DriverError as error:  # closing never raises; the servos may still hold
                    log.warning("SO-101: torque off at close failed: %s", error)
            self._bus.close()
            self._opened = False
        if self.camera is not None:
            self.camera.close()

    # -- state ---------------------------------------------------------------------------------
    def clock(self) -> float:
        return time.monotonic()

    def joint_state(self) -> JointState:
        """Stamped halfway through its sync read: each servo answers with its position somewhere
        between the request and the last answer (a loaded host's late return does not shift it)."""
        with self._lock:
            asked = self.clock()
            states = self._bus_states()
            stamp = (asked + self.clock()) / 2.0
        position = [self._joints[n].to_radians(states[self._joints[n].servo_id].position) for n in self.joint_names]
        velocity = [self._joints[n].direction * ticks_to_radians(states[self._joints[n].servo_id].speed)
                    for n in self.joint_names]
        return JointState(self.joint_names, np.array(position), np.array(velocity), stamp)

    def camera_frame(self) -> CameraFrame:
        if self.camera is None:
            raise DriverError("the SO-101 has no camera here (lfp bridge --backend so101 --camera SPEC)")
        latest = self.camera.read_latest(_CAMERA_MAX_AGE_MS)
        state = self.joint_state()
        return CameraFrame(latest.image, self.clock() - latest.age_s(), state, key=None)

    def fault(self) -> Fault | None:
        if not self._opened:
            return Fault.operator(f"the servo bus {self.port} is not open")
        return self._latched or self._transient

    def recover(self, rest_position: np.ndarray | None = None) -> None:
        """Once the operator has dealt with it (a servo cooled, the arm freed): every servo read
        (none may report an error), torque on again holding where each is, the fault cleared.
        ``rest_position`` is not moved to: the driver plans its way there."""
        with self._lock:
            try:
                self._bus.read_states()
                self._bus.enable_torque()
            except ServoFault as error:
                raise DriverError(f"the SO-101 is still in fault: {error}") from None
            self._latched = self._transient = None

    # -- commands ------------------------------------------------------------------------------
    def follow(self, trajectory: JointTrajectory, keep_going: KeepGoing | None = None) -> bool:
        self._check_command(trajectory)
        return self._stream(trajectory, keep_going, ()).completed

    def pick_place(self, motion: PickPlaceMotion, keep_going: KeepGoing | None = None) -> PickPlaceReport:
        """The whole motion in one stream; the jaw's goal closed from the grasp time, open from
        the release time. Closed on something: the jaw measured short of its closed goal just
        before the release."""
        self._check_command(motion.trajectory)
        jaw = self._robot.gripper_joints[0]
        closed, started = [None], self.clock()

        def watch_jaw(t: float, measured) -> None:
            if motion.grasp_time < t < motion.release_time:
                closed[0] = self._holding(measured[jaw])

        def segment_at(t: float) -> int:
            return 1 + (t > motion.grasp_time) + (t > motion.release_time)

        events = [(motion.grasp_time, {jaw: self._robot.gripper_closed}),
                  (motion.release_time, {jaw: self._robot.gripper_open})]
        try:
            result = self._stream(motion.trajectory, keep_going, events, watch_jaw)
        except DriverError as error:
            raise failed_in_segment(error, segment_at(self.clock() - started), closed[0])
        segment = 3 if result.completed else segment_at(result.stopped_at)
        return PickPlaceReport(result.completed, segment, closed[0], self.clock() - started)

    def gripper(self, command: GripperCommand) -> bool:
        """The jaw to the robot's closed or open angle; returns once it has stopped (at most
        ``gripper_timeout_s``): True if it stopped short of closed, on something."""
        self._refuse_in_fault()
        jaw = self._robot.gripper_joints[0]
        goal = self._robot.gripper_closed if command.closed else self._robot.gripper_open
        period = 1.0 / self.rate_hz
        with self._lock:
            self._write({jaw: goal})
        deadline, last, still = self.clock() + self.gripper_timeout_s, None, 0
        while self.clock() < deadline:
            time.sleep(period)
            with self._lock:
                position = self._read()[jaw]
            still = still + 1 if last is not None and abs(position - last) < 2 * ticks_to_radians(1) else 0
            last = position
            if still >= 3:  # at rest for three ticks
                break
        return bool(command.closed and last is not None and self._holding(last))

    def stop(self) -> None:
        """Every arm servo's goal at its present position (a running motion ends at its next tick)."""
        self._stop_requested.set()
        with self._lock:
            try:
                self._hold()
            except DriverError as error:  # allowed in every state: a bus that cannot be read holds its last goals
                log.warning("SO-101: stop could not read the servos: %s", error)

    # -- the bus -------------------------------------------------------------------------------
    def _stream(self, trajectory: JointTrajectory, keep_going: KeepGoing | None, events, on_tick=None):
        self._stop_requested.clear()
        keep = keep_going or (lambda: True)
        names = self.arm_joint_names

        def write(goals) -> None:
            with self._lock:
                self._write(goals)

        def read():
            with self._lock:
                return self._read()

        stream = GoalStream(names, write, read, period_s=1.0 / self.rate_hz,
                            tracking_limit_rad=self.tracking_limit_rad,
                            arrival_tolerance_rad=self.arrival_tolerance_rad, settle_timeout_s=self.settle_timeout_s,
                            clock=self.clock)
        try:
            result = stream.run(trajectory, lambda: keep() and not self._stop_requested.is_set(), events, on_tick)
        except MotionError as error:
            self._latched = Fault.operator(f"{error}; free the arm, then recover")
            self._hold_quietly()
            raise
        except DriverError:
            self._hold_quietly()
            raise
        if not result.completed:
            self._hold_quietly()
        if self.recorder is not None and len(result.times):
            self.recorder.log_motion(names, result.times, result.positions)
        return result

    def _bus_states(self):
        """One sync read; a servo's failure becomes the fault it is."""
        try:
            states = self._bus.read_states()
        except ServoFault as error:
            if error.kind == "operator":
                self._latched = error.fault
            else:
                self._transient = error.fault
            raise
        self._transient = None
        return states

    def _read(self) -> dict[str, float]:
        states = self._bus_states()
        self._last_read = {n: self._joints[n].to_radians(states[self._joints[n].servo_id].position)
                           for n in self.joint_names}
        return self._last_read

    def _write(self, goals) -> None:
        self._bus.write_goals(self.calibration.to_ticks(goals))

    def _hold(self) -> None:
        """The arm's goals at its present position; the jaw's left as they were (a jaw stalled on
        the puck keeps squeezing it)."""
        self._write(self._arm_only(self._read()))

    def _arm_only(self, positions) -> dict[str, float]:
        return {name: positions[name] for name in self.arm_joint_names}

    def _hold_quietly(self) -> None:
        """Hold where the servos are; if they cannot be read, where they were last read."""
        with self._lock:
            try:
                self._hold()
            except DriverError:
                if self._last_read is not None:
                    try:
                        self._write(self._arm_only(self._last_read))
                    except DriverError as error:
                        log.warning("SO-101: could not hold the arm: %s", error)

    def _holding(self, jaw_radians: float) -> bool:
        closed, opened = self._robot.gripper_closed, self._robot.gripper_open
        return bool((jaw_radians - closed) * np.sign(opened - closed) > HOLDING_MARGIN_RAD)

    def _refuse_in_fault(self) -> None:
        if self._latched is not None:
            raise RobotFaultError(f"the SO-101 is in fault: {self._latched}")
        if not self._opened:
            raise RobotFaultError(f"the servo bus {self.port} is not open")

    def _check_command(self, trajectory: JointTrajectory) -> None:
        if not isinstance(trajectory, JointTrajectory) or tuple(trajectory.joint_names) != self.arm_joint_names:
            raise CommandRefusedError(f"a motion must be a JointTrajectory of the arm's joints {self.arm_joint_names}")
        self._refuse_in_fault()
        low, high = self._limits.lower, self._limits.upper
        outside = (trajectory.positions < low - 1e-9) | (trajectory.positions > high + 1e-9)
        if outside.any():
            joint = self.arm_joint_names[int(np.argmax(outside.any(axis=0)))]
            raise CommandRefusedError(f"the trajectory takes {joint} outside its calibrated range")

    def _calibrated_limits(self) -> JointLimits:
        urdf = shipped_arm_joint_limits(self._robot)
        ranges = np.array([self._joints[n].range_radians for n in self.arm_joint_names])
        return JointLimits(names=urdf.names, lower=np.maximum(urdf.lower, ranges[:, 0]),
                           upper=np.minimum(urdf.upper, ranges[:, 1]), velocity=urdf.velocity,
                           acceleration=urdf.acceleration, jerk=urdf.jerk)
