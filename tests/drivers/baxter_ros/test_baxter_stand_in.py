"""The Baxter stand-in on a real rosmaster, driven through the bridge's hardware in this process
(BaxterRosHardware with the stand-in's extras): what the real robot enforces, it enforces (joint
limits, the 0.2 s command timeout, enable and e-stop, the gripper's calibration), and
BaxterRosHardware reports each as the robot's fault. (rospy allows one node per process, on one
master: the in-process node of this module is this test run's only one.)"""

import json
import os
import time

import numpy as np
import pytest

from lfp_baxter.core.errors import DriverError, StaleFrameError
from lfp_baxter.core.grid import Cell
from lfp_baxter.core.types import GripperCommand, JointTrajectory
from lfp_baxter.drivers.baxter_ros.conversions import image_to_rgb, ros_trajectory_to_core
from lfp_baxter.drivers.baxter_ros.hardware import BaxterRosConfig, BaxterRosHardware
from lfp_baxter.drivers.baxter_ros.processes import ros_environment, rosmaster, start_stand_in, stop_process, tell
from lfp_baxter.drivers.baxter_ros.stand_in.extras import BaxterWithStandInExtras


@pytest.fixture(scope="module")
def robot(tmp_path_factory):
    """The stand-in (its own process, as fast as the CPU can) and the bridge's hardware on it."""
    log_path = tmp_path_factory.mktemp("stand-in") / "stand_in.log"
    saved = dict(os.environ)
    with rosmaster() as master, open(log_path, "w") as log:
        stand_in = start_stand_in(master, "--realtime-factor", "0", log=log)
        os.environ.update(ros_environment(master))
        hardware = BaxterWithStandInExtras(BaxterRosConfig(recover_timeout_s=10.0))
        try:
            hardware.open()
            yield hardware, stand_in
        finally:
            hardware.close()
            stop_process(stand_in)
            os.environ.clear()
            os.environ.update(saved)


def _wrist_turn(hardware, angle: float, duration: float = 0.6) -> JointTrajectory:
    """A smooth turn of the wrist roll by ``angle`` from where the arm is."""
    here = hardware.arm_position()
    times = np.linspace(0.0, duration, 25)
    s = 0.5 - 0.5 * np.cos(np.pi * times / duration)
    ds = 0.5 * np.pi / duration * np.sin(np.pi * times / duration)
    delta = np.zeros(7)
    delta[6] = angle
    return JointTrajectory(hardware.arm_joint_names, times, here + np.outer(s, delta), np.outer(ds, delta),
                           np.zeros((len(times), 7)))


def _until(predicate, timeout_s: float = 5.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.02)
    return False


def test_the_stand_in_serves_baxters_topics_with_a_calibrated_gripper_and_the_sims_extras(robot):
    hardware, _ = robot
    assert hardware.fault() is None
    state = hardware.joint_state()
    assert set(hardware.arm_joint_names) <= set(state.names)
    frame = hardware.camera_frame()
    assert frame.image.shape == (480, 640, 3) and frame.image.dtype == np.uint8 and frame.image.std() > 5
    assert abs(frame.joint_state.stamp - frame.stamp) < 0.05
    assert hardware._gripper_state.calibrated  # open() calibrated it, as it must be before use
    assert hardware.serves("reset_puck") and hardware.serves("empty_scene")
    assert hardware.describe()["stand_in"] is True


def test_a_real_baxters_hardware_offers_none_of_the_stand_ins_extras():
    hardware = BaxterRosHardware()
    assert not any(hardware.serves(name) for name in ("reset_puck", "empty_scene", "inject"))
    assert "stand_in" not in hardware.describe()


def test_a_trajectory_moves_the_arm_and_the_next_frame_is_taken_after_it(robot):
    hardware, _ = robot
    before = hardware.arm_position()
    first = hardware.camera_frame()
    assert hardware.follow(_wrist_turn(hardware, 0.1))
    after = hardware.arm_position()
    assert after[6] - before[6] == pytest.approx(0.1, abs=2e-3)
    assert np.abs(after[:6] - before[:6]).max() < 2e-3
    frame = hardware.camera_frame()
    assert frame.stamp >= hardware._motion_ended and frame.stamp > first.stamp
    assert np.abs(frame.joint_state.select(hardware.arm_joint_names) - after).max() < 1e-3
    assert hardware.follow(_wrist_turn(hardware, -0.1))


def test_keep_going_false_cancels_the_goal_and_holds_the_arm(robot):
    hardware, stand_in = robot
    before = hardware.arm_position()
    tell(stand_in, "realtime:1")
    try:
        start = time.monotonic()
        turn = _wrist_turn(hardware, 0.3, duration=2.0)
        assert hardware.follow(turn, keep_going=lambda: time.monotonic() - start < 0.6) is False
        stopped_at = hardware.arm_position()
        time.sleep(0.3)
        assert np.abs(hardware.arm_position() - stopped_at).max() < 3e-3  # held, not carried on
        assert 0.005 < stopped_at[6] - before[6] < 0.25  # stopped part of the way
    finally:
        tell(stand_in, "realtime:0")
    assert hardware.follow(_back_to(hardware, before))


def test_a_goal_outside_the_joint_limits_is_refused_and_nothing_moves(robot):
    hardware, _ = robot
    limits = hardware.limits
    before = hardware.arm_position()
    bad = _wrist_turn(hardware, float(limits.upper[6] - before[6] + 0.2), duration=1.0)
    with pytest.raises(DriverError, match="position limits"):
        hardware.follow(bad)
    assert np.abs(hardware.arm_position() - before).max() < 1e-3


def test_a_joint_command_not_renewed_within_0_2_s_stops_the_arm(robot):
    hardware, stand_in = robot
    msgs = hardware._msgs
    tell(stand_in, "realtime:1")
    try:
        before = hardware.arm_position()
        target = before.copy()
        target[6] += 0.5  # 0.5 rad at half the wrist's velocity limit: about 0.7 s if it were renewed
        sent = time.monotonic()
        hardware._joint_command.publish(msgs.JointCommand(mode=msgs.JointCommand.POSITION_MODE,
                                                          command=target.tolist(), names=list(hardware.arm_joint_names)))
        assert _until(lambda: abs(hardware.arm_position()[6] - before[6]) > 0.01, 2.0)  # it moves ...
        time.sleep(max(0.0, sent + 1.2 - time.monotonic()))  # long enough to have got there
        held = hardware.arm_position()
        time.sleep(0.3)
        assert np.abs(hardware.arm_position() - held).max() < 2e-3  # ... and holds once commands stop
        assert held[6] - before[6] < 0.3  # one command moves it for 0.2 s: about a third of the way
    finally:
        tell(stand_in, "realtime:0")
    assert hardware.follow(_back_to(hardware, before))


def _back_to(hardware, target, duration: float = 1.0) -> JointTrajectory:
    here = hardware.arm_position()
    times = np.linspace(0.0, duration, 25)
    s = 0.5 - 0.5 * np.cos(np.pi * times / duration)
    ds = 0.5 * np.pi / duration * np.sin(np.pi * times / duration)
    delta = target - here
    return JointTrajectory(hardware.arm_joint_names, times, here + np.outer(s, delta), np.outer(ds, delta),
                           np.zeros((len(times), 7)))


def test_an_estop_is_a_fault_until_the_operator_releases_resets_and_enables(robot):
    hardware, stand_in = robot
    tell(stand_in, "estop")
    assert _until(lambda: (hardware.fault() or "").startswith("e-stop pressed"))
    with pytest.raises(DriverError, match="e-stop"):
        hardware.follow(_wrist_turn(hardware, 0.05))
    with pytest.raises(DriverError, match="gripper"):
        hardware.gripper(GripperCommand(1.0))
    tell(stand_in, "enable")  # refused while the button is pressed
    time.sleep(0.2)
    assert hardware.fault().startswith("e-stop pressed")
    tell(stand_in, "release_estop")
    assert _until(lambda: "released" in (hardware.fault() or ""))
    tell(stand_in, "reset")
    assert _until(lambda: "disabled" in (hardware.fault() or ""))
    tell(stand_in, "enable")
    hardware.recover(None)  # returns once the operator has cleared it
    assert hardware.fault() is None
    assert hardware.follow(_wrist_turn(hardware, 0.02)) and hardware.follow(_wrist_turn(hardware, -0.02))


def test_an_uncalibrated_gripper_refuses_to_move_and_the_bridge_calibrates_it_again(robot):
    hardware, _ = robot
    hardware._gripper("clear_calibration", {}, 3.0)  # as after the robot restarted
    with pytest.raises(DriverError, match="not calibrated"):
        hardware._gripper("go", {"position": 0.0}, 3.0)
    assert hardware.gripper(GripperCommand(1.0)) is False  # calibrated first: it moves, holding nothing
    assert hardware._gripper_state.calibrated


def test_dropped_topics_are_the_robots_fault(robot):
    hardware, stand_in = robot
    tell(stand_in, "drop:joint_states")
    try:
        assert _until(lambda: "not publishing" in (hardware.fault() or ""), 3.0)
        with pytest.raises(StaleFrameError, match="joint state"):
            hardware.joint_state()
    finally:
        tell(stand_in, "restore:joint_states")
    assert _until(lambda: hardware.fault() is None, 3.0)
    tell(stand_in, "drop:camera")
    try:
        time.sleep(hardware.config.frame_timeout_s + 0.2)
        with pytest.raises((StaleFrameError, DriverError), match="frame"):
            hardware.camera_frame()
    finally:
        tell(stand_in, "restore:camera")
    assert hardware.camera_frame().image.shape == (480, 640, 3)


def test_the_stand_ins_timed_faults_land_in_a_carry_and_end_by_themselves(robot, tmp_path):
    hardware, stand_in = robot
    tell(stand_in, "drop_for:joint_states:1.0")  # past the 0.5 s a joint state may be old
    assert _until(lambda: "not publishing" in str(hardware.fault() or ""), 2.0)
    assert _until(lambda: hardware.fault() is None, 3.0)  # restored by the stand-in itself
    tell(stand_in, "drop:trajectory_action")  # a stalled action server: the goal gets no result
    try:
        with pytest.raises(DriverError, match="did not end"):
            hardware.follow(_wrist_turn(hardware, 0.05, 0.2))
    finally:
        tell(stand_in, "restore:trajectory_action")
    assert hardware.follow(_wrist_turn(hardware, -0.05, 0.2)) is True


def test_the_sims_extras_reset_the_puck_and_render_the_empty_table(robot):
    hardware, _ = robot
    hardware.reset_puck(Cell(3, 4))
    with_puck = hardware.camera_frame().image
    scene = hardware.empty_scene()
    assert scene.grid_image.shape == scene.background.shape == (480, 640, 3)
    assert np.abs(with_puck.astype(int) - scene.background.astype(int)).max() > 50  # the puck is not in it
    with pytest.raises(DriverError, match="reset_puck"):
        hardware.reset_puck(Cell(99, 0))


def test_image_conversion_handles_bgr_padding_and_refuses_other_encodings():
    from sensor_msgs.msg import Image

    rgb = np.arange(2 * 3 * 3, dtype=np.uint8).reshape(2, 3, 3)
    padded = np.zeros((2, 12), dtype=np.uint8)
    padded[:, :9] = rgb[:, :, ::-1].reshape(2, 9)
    msg = Image(height=2, width=3, encoding="bgr8", step=12, data=padded.tobytes())
    assert np.array_equal(image_to_rgb(msg), rgb)
    with pytest.raises(DriverError, match="mono8"):
        image_to_rgb(Image(height=2, width=3, encoding="mono8", step=3, data=bytes(6)))


def test_a_ros_trajectory_is_reordered_and_checked():
    from trajectory_msgs.msg import JointTrajectory as RosTrajectory, JointTrajectoryPoint
    import rospy

    names = ("a", "b")
    ros = RosTrajectory(joint_names=["b", "a"], points=[
        JointTrajectoryPoint(positions=[1.0, 2.0], velocities=[0, 0], accelerations=[0, 0],
                             time_from_start=rospy.Duration(0.5)),
        JointTrajectoryPoint(positions=[3.0, 4.0], velocities=[0, 0], accelerations=[0, 0],
                             time_from_start=rospy.Duration(1.5))])
    trajectory = ros_trajectory_to_core(ros, names)
    assert trajectory.times.tolist() == [0.0, 1.0] and trajectory.positions.tolist() == [[2.0, 1.0], [4.0, 3.0]]
    with pytest.raises(ValueError, match="not the limb's"):
        ros_trajectory_to_core(ros, ("a", "c"))
    ros.points = ros.points[:1]
    with pytest.raises(ValueError, match="at least 2"):
        ros_trajectory_to_core(ros, names)
