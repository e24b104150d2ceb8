"""SimServoPlant and the sim-backed stand-in: the MuJoCo SO-101 behind the vendor's SDK on a pty,
read through the stand-in's own calibration (offsets and directions that are not the identity)."""

import time

import numpy as np
import pytest

from lfp_baxter.core.types import GripperCommand
from lfp_baxter.drivers.grid_arm.motion.joint_planning import plan_through_waypoints
from lfp_baxter.drivers.mujoco_sim import physics
from lfp_baxter.drivers.so101.calibration import ArmCalibration
from lfp_baxter.drivers.so101.hardware import So101Hardware
from lfp_baxter.drivers.so101.stand_in.sim_plant import HOMING_OFFSETS, SERVO_MOUNTING
from lfp_baxter.drivers.so101.stand_in.sim_stand_in import So101StandInHardware, start_sim_stand_in
from lfp_baxter.drivers.so101.sts3215 import ticks_to_radians

TICK = ticks_to_radians(1)


@pytest.fixture(scope="module")
def stand_in():
    with start_sim_stand_in() as running:
        yield running


@pytest.fixture
def hardware(stand_in):
    hw = So101Hardware(stand_in.port, stand_in.calibration, camera=stand_in.camera(), arrival_tolerance_rad=2 * TICK)
    hw.open()
    yield hw
    hw.close()


def _sim_joints(stand_in, names):
    model, data = stand_in.sim.scene.model, stand_in.sim.data
    return np.array([data.qpos[model.joint(n).qposadr[0]] for n in names])


def test_the_stand_in_mounting_is_no_identity():
    assert {d for _, d in SERVO_MOUNTING.values()} == {1, -1}
    assert all(zero != 2048 for zero, _ in SERVO_MOUNTING.values()) and all(HOMING_OFFSETS.values())


def test_readings_through_its_calibration_are_the_sims_joints(hardware, stand_in):
    state = hardware.joint_state()
    np.testing.assert_allclose(state.position, _sim_joints(stand_in, state.names), atol=1.0 * TICK)
    flipped = ArmCalibration(tuple(j if j.name != "shoulder_pan" else type(j)(j.name, j.servo_id, j.zero_ticks, -j.direction,
                                                                               j.min_ticks, j.max_ticks)
                                   for j in stand_in.calibration.joints))
    wrong = So101Hardware(stand_in.port, flipped)  # not opened: only its conversion is used
    assert wrong.calibration.joint("shoulder_pan").to_radians(
        stand_in.calibration.joint("shoulder_pan").to_ticks(state.position[0])) == pytest.approx(-state.position[0], abs=TICK)


def test_a_followed_trajectory_moves_the_sims_arm_in_real_time(hardware, stand_in):
    start = hardware.arm_position()
    goal = np.array(hardware.robot.ik_posture)
    trajectory = plan_through_waypoints([start, goal], hardware.limits).trajectory
    sim_started, wall_started = float(stand_in.sim.data.time), time.monotonic()
    assert hardware.follow(trajectory)
    wall = time.monotonic() - wall_started
    assert float(stand_in.sim.data.time) - sim_started == pytest.approx(wall, abs=0.1)
    np.testing.assert_allclose(_sim_joints(stand_in, hardware.arm_joint_names), goal, atol=3 * TICK)
    assert stand_in.plant.lagged_s < 0.5


def test_the_jaw_closing_on_the_puck_grasps_it_and_opening_lets_go(hardware, stand_in):
    sim = stand_in.sim
    puck = sim.scene.puck_body
    with sim.lock:  # the world's side: a person holds the puck between the open jaws (it would
        # fall the scaled table's 9 mm of grasp reach before the bus's close arrives)
        sim.scene.model.body_gravcomp[puck] = 1.0
        physics.put_puck(sim.scene, sim.data, physics.grasp_point(sim.scene, sim.data))
    try:
        stand_in.plant.resynchronise()
        hardware.gripper(GripperCommand(0.0))
        assert sim.holding_puck()
        hardware.gripper(GripperCommand(1.0))
        assert not sim.holding_puck()
    finally:
        with sim.lock:
            sim.scene.model.body_gravcomp[puck] = 0.0


def test_torque_off_leaves_the_arm_limp_where_it_is(hardware, stand_in):
    hardware.close()
    before = _sim_joints(stand_in, hardware.arm_joint_names)
    stand_in.plant.present()
    time.sleep(0.2)
    stand_in.plant.present()
    np.testing.assert_allclose(_sim_joints(stand_in, hardware.arm_joint_names), before, atol=0.01)


def test_the_stand_in_hardware_serves_the_sims_camera_and_puck_and_closes_the_stand_in():
    from lfp_baxter.core.grid import Cell

    with start_sim_stand_in() as own:
        hw = So101StandInHardware(own)
        hw.open()
        try:
            assert hw.serves("reset_puck") and hw.serves("empty_scene")
            hw.reset_puck(Cell(3, 2))
            assert own.sim.true_puck_cell()[0] == Cell(3, 2)
            frame = hw.camera_frame()
            camera = own.sim.world.camera
            assert frame.image.shape == (camera.height, camera.width, 3)
            assert abs(frame.stamp - hw.clock()) < 0.5 and frame.joint_state.names[-1] == "gripper"
        finally:
            hw.close()
        assert own.sim.camera is None  # the stand-in closed with the hardware
