"""``drivers/cameras/camera_override.py``: a robot that sees through another camera."""

import time

import numpy as np
import pytest

from lfp_baxter.core.errors import DriverError, StaleFrameError
from lfp_baxter.core.grid import Cell
from lfp_baxter.drivers.cameras.camera_override import CameraOverride
from lfp_baxter.drivers.cameras.opencv_camera import OpenCvCamera
from lfp_baxter.drivers.mujoco_sim.hardware import MujocoHardware
from lfp_baxter.robots.workspace import load_workspace
from tests.support.camera_video import sim_renders, write_video

SEEN = Cell(9, 5)  # the puck in the video; the sim's own puck lies elsewhere


@pytest.fixture(scope="module")
def video(tmp_path_factory):
    frame = sim_renders([SEEN])[0]
    return write_video(tmp_path_factory.mktemp("video") / "table.avi", [frame] * 4, fps=20)


@pytest.fixture()
def hardware():
    hw = MujocoHardware(load_workspace(), start_cell=Cell(1, 1))
    hw.open()
    hw.park_arm_clear()
    yield hw
    hw.close()


def test_frames_come_from_the_camera_stamped_on_the_robots_clock_with_its_joints(hardware, video):
    own = hardware.render()
    wrapped = CameraOverride(hardware, OpenCvCamera(video, loop=True))
    try:
        frame = wrapped.camera_frame()
        assert frame.image.shape == (480, 640, 3) and not np.array_equal(frame.image, own)
        assert frame.key is None  # never taken for a frame seen before
        assert np.array_equal(frame.joint_state.position, hardware.joint_state().position)
        assert hardware.clock() - 0.1 <= frame.stamp <= hardware.clock()  # grabbed under 100 ms ago
        # Everything else is the hardware's; its own empty scene (a render) is not this camera's.
        assert wrapped.arm_joint_names == hardware.arm_joint_names and wrapped.limits is hardware.limits
        assert wrapped.serves("reset_puck") and not wrapped.serves("empty_scene")
        assert wrapped.describe()["backend"] == "mujoco_sim" and wrapped.describe()["camera_source"]["loop"] is True
    finally:
        wrapped.camera.close()


def test_a_driver_over_it_locates_the_puck_the_camera_sees(hardware, video, tmp_path):
    from lfp_baxter.calibration.camera.camera_calibration import calibrate_camera
    from lfp_baxter.calibration.camera.camera_pose import workspace_camera
    from lfp_baxter.drivers.grid_arm.driver import GridArmConfig, GridArmDriver

    workspace = load_workspace()
    scene = hardware.empty_scene()  # the calibration as `lfp calibrate` would have written it
    calibrate_camera(scene.grid_image, scene.background, workspace_camera(workspace.camera)[0], workspace).save(tmp_path)
    driver = GridArmDriver(CameraOverride(hardware, OpenCvCamera(video, loop=True)),
                           GridArmConfig(motion="kinematic", calibration_dir=tmp_path, start_cell=Cell(1, 1)))
    with driver:
        sighting = driver.locate_puck()
        assert sighting.found and sighting.cell == SEEN
        assert hardware.true_puck_cell()[0] != SEEN  # what the sim renders is not what was seen


def test_stale_and_mismatched_frames_are_errors_not_data(hardware, video, tmp_path):
    wrapped = CameraOverride(hardware, OpenCvCamera(video), max_age_ms=150)  # no loop: 4 frames, 0.2 s
    try:
        time.sleep(0.5)
        with pytest.raises(StaleFrameError, match="at most 150 ms accepted: the video file ended after 4 frames"):
            wrapped.camera_frame()
    finally:
        wrapped.camera.close()
    small = write_video(tmp_path / "small.avi", [np.zeros((240, 320, 3), np.uint8)] * 2)
    wrapped = CameraOverride(hardware, OpenCvCamera(small, loop=True))
    try:
        with pytest.raises(DriverError, match="gives 320 x 240 frames, the workspace's camera is 640 x 480: open it to resize"):
            wrapped.camera_frame()
    finally:
        wrapped.camera.close()
    resized = CameraOverride(hardware, OpenCvCamera(small, loop=True, size=(640, 480)))
    try:
        assert resized.camera_frame().image.shape == (480, 640, 3)
    finally:
        resized.camera.close()
