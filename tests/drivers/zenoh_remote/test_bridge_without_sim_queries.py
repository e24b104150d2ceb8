"""A bridge that serves only what a real Baxter's can (no ``sim/reset_puck``, no ``sim/empty_scene``):
the client calibrates the camera with an operator clearing the table, and resets the puck by
carrying it with the arm from where the camera sees it. The robot behind it is the simulation,
whose truth the test checks against; the client is the same ZenohDriver as always."""

import mujoco
import numpy as np
import pytest

from lfp_baxter.calibration.camera.camera_calibration import calibrate_camera
from lfp_baxter.calibration.camera.camera_pose import workspace_camera
from lfp_baxter.core.errors import CommandRefusedError, DriverError
from lfp_baxter.drivers.mujoco_sim import MujocoSimDriver, SimConfig
from lfp_baxter.drivers.registry import open_driver
from lfp_baxter.drivers.zenoh_remote.bridge.server import Bridge
from lfp_baxter.drivers.zenoh_remote.bridge.process import free_port
from lfp_baxter.drivers.hardware import Hardware
from lfp_baxter.core.grid import Action, Cell


class HardwareLike(Hardware):
    """A connected sim driver's hardware as a real robot's bridge sees it: everything but what
    only a simulator can do (no reset_puck, no empty_scene)."""

    def __init__(self, sim) -> None:
        self.inner = sim.hardware
        self.lock = self.inner.lock
        self.start_tolerance_rad = self.inner.start_tolerance_rad

    robot = property(lambda self: self.inner.robot)
    arm_joint_names = property(lambda self: self.inner.arm_joint_names)
    limits = property(lambda self: self.inner.limits)

    def joint_state(self):
        return self.inner.joint_state()

    def clock(self):
        return self.inner.clock()

    def camera_frame(self):
        return self.inner.camera_frame()

    def fault(self):
        return self.inner.fault()

    def follow(self, trajectory, keep_going=None):
        return self.inner.follow(trajectory, keep_going)

    def pick_place(self, motion, keep_going=None):
        return self.inner.pick_place(motion, keep_going)

    def gripper(self, command):
        return self.inner.gripper(command)

    def stop(self):
        self.inner.stop()


@pytest.fixture(scope="module")
def hardware_like():
    with MujocoSimDriver(SimConfig(motion="kinematic")) as sim:  # the arm still follows trajectories in physics
        side = HardwareLike(sim)
        port = free_port()
        with Bridge(side, robot_id="hwlike", port=port):
            yield sim, side, f"zenoh://127.0.0.1:{port}/hwlike"


def test_without_a_calibration_the_driver_connects_but_refuses_to_look(hardware_like):
    _, _, spec = hardware_like
    with open_driver(spec) as driver:
        with pytest.raises(CommandRefusedError, match="lfp calibrate"):
            driver.observe()
        with pytest.raises(DriverError, match="needs an operator"):  # nobody to clear the table
            driver.capture_empty_scene()


def test_an_operator_clears_the_table_for_the_calibration_and_the_arm_carries_the_puck(hardware_like, tmp_path):
    sim, side, spec = hardware_like
    ws = sim.workspace
    asked = []

    def operator(what: str) -> None:  # the person at the table, doing as asked
        asked.append(what)
        with side.lock:
            if "off the table" in what:
                adr = sim.scene.puck_qpos_adr
                sim.data.qpos[adr : adr + 3] = [0.0, 3.0, -0.5]
                mujoco.mj_forward(sim.scene.model, sim.data)
            else:
                sim.move_puck_by_hand(ws.cell_centre_xy(Cell(3, 6)) + [0.007, -0.004])

    with open_driver(spec, operator=operator) as driver:
        scene = driver.capture_empty_scene()
    assert len(asked) == 2 and "off the table" in asked[0] and "back" in asked[1]
    info, _ = workspace_camera(ws.camera)
    calibration = calibrate_camera(scene.grid_image, scene.background, info, ws)
    assert np.linalg.norm(calibration.pose.position - sim.calibration.pose.position) < 0.002
    calibration.save(tmp_path / "cal")

    with open_driver(spec, calibration_dir=tmp_path / "cal") as driver:
        driver.reset_puck(Cell(11, 2))  # no sim query: the arm carries it from where it is seen
        with side.lock:
            cell, error = sim.true_puck_cell()
        assert cell == Cell(11, 2) and error <= 0.005
        outcome = driver.perform(Action.UP)
        with side.lock:
            cell, _ = sim.true_puck_cell()
        assert outcome.start == Cell(11, 2) and outcome.cell == Cell(11, 3) == cell
