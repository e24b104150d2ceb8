"""So101Hardware: the vendor's SDK, unmodified, against the stand-in's pty (its first-order plant),
through a calibration that is not the identity (offsets and a direction of -1)."""

import threading
import time

import numpy as np
import pytest

from lfp_baxter.core.errors import CommandRefusedError, DriverError, MotionError, RobotFaultError
from lfp_baxter.core.types import GripperCommand, JointTrajectory
from lfp_baxter.drivers.grid_arm.motion.joint_planning import plan_through_waypoints
from lfp_baxter.drivers.hardware import PickPlaceMotion
from lfp_baxter.drivers.so101.bus_faults import ServoFault, ServoTimeoutError
from lfp_baxter.drivers.so101.calibration import ArmCalibration, JointCalibration
from lfp_baxter.drivers.so101.hardware import So101Hardware
from lfp_baxter.drivers.so101.stand_in.plant import FirstOrderPlant
from lfp_baxter.drivers.so101.stand_in.server import ServoBusStandIn
from lfp_baxter.drivers.so101.sts3215 import SO101_SERVO_IDS, ticks_to_radians

TICK = ticks_to_radians(1)
#: joint -> (reading at its zero, direction): every shaft starts at 2048, so joint angles start off zero.
_ZEROS = {"shoulder_pan": (2000, 1), "shoulder_lift": (2100, -1), "elbow_flex": (1900, 1), "wrist_flex": (2048, -1),
          "wrist_roll": (2048, 1), "gripper": (2048, 1)}


def _calibration(zeros=_ZEROS) -> ArmCalibration:
    return ArmCalibration(tuple(JointCalibration(name, SO101_SERVO_IDS[name], zero, direction, zero - 1000, zero + 1000)
                                for name, (zero, direction) in zeros.items()))


class StuckServo(FirstOrderPlant):
    """A plant whose servo ``stuck`` never moves (a jammed joint): the goals it is given are ignored."""

    def __init__(self, stuck: int, **options) -> None:
        super().__init__(dict.fromkeys(SO101_SERVO_IDS.values(), 2048), **options)
        self.stuck = stuck

    def set_goals(self, goals) -> None:
        super().set_goals({i: g for i, g in goals.items() if i != self.stuck})


@pytest.fixture
def hardware(stand_in):
    hw = So101Hardware(stand_in.port, _calibration(), arrival_tolerance_rad=2 * TICK)
    hw.open()
    yield hw
    hw.close()


def _move(hw, delta) -> JointTrajectory:
    start = hw.arm_position()
    return plan_through_waypoints([start, start + np.asarray(delta)], hw.limits).trajectory


def _torque(stand_in) -> list[int]:
    return [m.get("Torque_Enable") for m in stand_in.model.memories.values()]


def test_open_enables_torque_and_the_joint_state_is_the_calibrated_reading(hardware, stand_in):
    assert _torque(stand_in) == [1] * 6
    state = hardware.joint_state()
    assert state.names == hardware.robot.arm_joints + ("gripper",)
    expected = [direction * (2048 - zero) * TICK for zero, direction in _ZEROS.values()]
    np.testing.assert_allclose(state.position, expected, atol=1e-9)
    assert abs(state.stamp - time.monotonic()) < 0.5 and hardware.fault() is None
    assert not hardware.serves("reset_puck") and not hardware.serves("empty_scene")


def test_follow_streams_the_trajectory_and_arrives_within_two_ticks(hardware):
    trajectory = _move(hardware, [0.3, -0.2, 0.25, -0.3, 0.4])
    started = time.monotonic()
    assert hardware.follow(trajectory) is True
    assert time.monotonic() - started == pytest.approx(trajectory.duration, abs=0.5)
    np.testing.assert_allclose(hardware.arm_position(), trajectory.positions[-1], atol=2 * TICK)


def test_keep_going_false_holds_the_arm_where_it_is(hardware):
    trajectory = _move(hardware, [0.6, 0, 0, 0, 0])
    asked = []
    assert hardware.follow(trajectory, keep_going=lambda: len(asked) < 10 and not asked.append(1)) is False
    held = hardware.arm_position()
    assert 0.0 < held[0] - trajectory.positions[0][0] < 0.6
    time.sleep(0.2)
    np.testing.assert_allclose(hardware.arm_position(), held, atol=3 * TICK)


def test_stop_from_another_thread_ends_a_running_motion(hardware):
    trajectory = _move(hardware, [0.6, 0, 0, 0, 0])
    result = []
    runner = threading.Thread(target=lambda: result.append(hardware.follow(trajectory)))
    runner.start()
    time.sleep(0.3)
    hardware.stop()
    runner.join(timeout=2.0)
    assert result == [False]


def test_a_trajectory_outside_the_calibrated_range_is_refused_before_anything_moves(hardware):
    start = hardware.arm_position()
    with pytest.raises(CommandRefusedError, match="elbow_flex"):
        hardware.follow(_trajectory(start, start + [0, 0, 2.0, 0, 0]))
    np.testing.assert_allclose(hardware.arm_position(), start, atol=TICK)


def _trajectory(a, b) -> JointTrajectory:
    zero = np.zeros(len(a))
    return JointTrajectory(("shoulder_pan", "shoulder_lift", "elbow_flex", "wrist_flex", "wrist_roll"),
                           np.array([0.0, 1.0]), np.vstack([a, b]), np.vstack([zero, zero]), np.vstack([zero, zero]))


def test_a_silent_servo_is_a_transient_fault_that_passes_when_it_answers_again(hardware, stand_in):
    stand_in.silence(3)
    with pytest.raises(ServoTimeoutError, match="servo 3"):
        hardware.joint_state()
    assert hardware.fault().kind == "transient" and "servo 3" in hardware.fault()
    stand_in.heal(3)
    hardware.joint_state()
    assert hardware.fault() is None
    hardware.recover()


def test_a_servo_falling_silent_during_a_motion_fails_it_as_transient(hardware, stand_in):
    trajectory = _move(hardware, [0.5, 0, 0, 0, 0])
    stand_in.silence(1, from_time=time.monotonic() + 0.2)
    with pytest.raises(DriverError, match="servo 1"):
        hardware.follow(trajectory)
    assert hardware.fault().kind == "transient"
    stand_in.heal(1)
    hardware.joint_state()
    assert hardware.fault() is None


def test_overload_is_an_operator_fault_latched_until_recover(hardware, stand_in):
    stand_in.set_errors(2, 0x20)
    with pytest.raises(ServoFault, match="overload"):
        hardware.joint_state()
    assert hardware.fault().kind == "operator"
    stand_in.heal(2)
    hardware.joint_state()  # reads well again, but the operator has not said so
    assert hardware.fault().kind == "operator"
    with pytest.raises(RobotFaultError, match="overload"):
        hardware.follow(_move(hardware, [0.1, 0, 0, 0, 0]))
    assert stand_in.model.memories[2].get("Torque_Enable") == 0  # the servo let go, as an STS3215 does
    hardware.recover()
    assert hardware.fault() is None and _torque(stand_in) == [1] * 6
    assert hardware.follow(_move(hardware, [0.1, 0, 0, 0, 0]))


def test_recover_refuses_while_a_servo_still_reports_its_error(hardware, stand_in):
    stand_in.set_errors(4, 0x04)
    with pytest.raises(ServoFault):
        hardware.joint_state()
    with pytest.raises(DriverError, match="still in fault.*overheat"):
        hardware.recover()


def test_a_servo_that_does_not_follow_is_an_operator_fault():
    with ServoBusStandIn(SO101_SERVO_IDS.values(), StuckServo(stuck=3)) as stand_in:
        hw = So101Hardware(stand_in.port, _calibration(), settle_timeout_s=0.3)
        hw.open()
        try:
            with pytest.raises(MotionError, match="elbow_flex.*did not follow"):
                hw.follow(_move(hw, [0, 0, 0.5, 0, 0]))
            assert hw.fault().kind == "operator"
        finally:
            hw.close()


def test_gripper_closes_and_opens_the_jaw_and_holds_nothing_on_air(hardware):
    robot = hardware.robot
    assert hardware.gripper(GripperCommand(0.0)) is False
    assert hardware.joint_state().position[-1] == pytest.approx(robot.gripper_closed, abs=2 * TICK)
    assert hardware.gripper(GripperCommand(1.0)) is False
    assert hardware.joint_state().position[-1] == pytest.approx(robot.gripper_open, abs=2 * TICK)


def test_pick_place_acts_the_jaw_at_the_grasp_and_the_release(hardware):
    start = hardware.arm_position()
    grasp, carry = start + [0.2, 0, 0, 0, 0], start + [0.2, 0, 0, 0, 0.3]
    plan = plan_through_waypoints([start, grasp, grasp, carry, carry, start], hardware.limits)
    times = plan.waypoint_times
    jaw = []
    motion = PickPlaceMotion(plan.trajectory, grasp_time=times[1] + 0.01, release_time=times[3] + 0.01)

    def watch() -> bool:
        jaw.append((time.monotonic(), hardware.joint_state().position[-1]))
        return True

    started = time.monotonic()
    report = hardware.pick_place(motion, keep_going=watch)
    assert report.completed and report.segment == 3 and report.closed_on_object is False
    closed = [t - started for t, q in jaw if q < hardware.robot.gripper_closed + 0.02]
    assert closed and motion.grasp_time - 0.05 < closed[0] < motion.release_time
    assert jaw[-1][1] == pytest.approx(hardware.robot.gripper_open, abs=0.02)


def test_close_turns_the_torque_off(stand_in):
    hw = So101Hardware(stand_in.port, _calibration())
    hw.open()
    hw.close()
    assert _torque(stand_in) == [0] * 6
    assert hw.fault().kind == "operator"
    hw.close()  # twice: never raises


def test_a_calibration_without_every_joint_is_refused():
    partial = ArmCalibration(_calibration().joints[:5])
    with pytest.raises(ValueError, match="gripper"):
        So101Hardware("/dev/null", partial)


def test_stop_holds_the_arm_and_leaves_the_jaws_goal(hardware, stand_in):
    hardware.gripper(GripperCommand(0.0))
    jaw_goal = stand_in.model.memories[6].get("Goal_Position")
    stand_in.model.memories[6].set("Goal_Position", jaw_goal - 40)  # as if squeezing: set on the servo's side
    hardware.stop()
    assert stand_in.model.memories[6].get("Goal_Position") == jaw_goal - 40
    arm = [stand_in.model.memories[i].get("Goal_Position") for i in range(1, 6)]
    assert arm == [stand_in.model.memories[i].get("Present_Position") for i in range(1, 6)]
