"""The robot's images with the camera's pose watched: unmoved, exactly today's; moved, registered
into the calibrated view. Real MuJoCo renders, a calibration made on the nominal sim before the move."""

import numpy as np
import pytest

from lfp_baxter.calibration.camera.table_view import undistort
from lfp_baxter.calibration.perception.arm_removal import ArmRemover
from lfp_baxter.calibration.perception.robot_silhouette import RobotSilhouette
from lfp_baxter.core.grid import Cell
from lfp_baxter.drivers.registry import open_driver


@pytest.fixture(scope="module")
def calibrated(tmp_path_factory):
    folder = tmp_path_factory.mktemp("cal")
    with open_driver("sim+kinematic") as driver:
        driver.calibration.save(folder)
        driver.reset_puck(Cell(4, 3))
        unmoved = driver.observe().image
    return folder, unmoved


def _grid_region(ws, calibration):
    corners = calibration.grid_corners_px(ws)
    (u0, v0), (u1, v1) = np.floor(corners.min(axis=0)).astype(int), np.ceil(corners.max(axis=0)).astype(int)
    return np.s_[v0 : v1 + 1, u0 : u1 + 1]


def test_an_unmoved_camera_s_images_are_exactly_today_s_with_the_arm_in_view(calibrated):
    folder, _ = calibrated
    with open_driver("sim", calibration_dir=folder) as driver:
        driver.reset_puck(Cell(4, 3))
        driver.perform("right")  # the arm in view at its retract point
        perception, cal = driver.perception, driver.calibration
        frame = driver.hardware.camera_frame()
        silhouette = RobotSilhouette(cal.info, cal.pose, driver.workspace.table_top_corners())
        today = undistort(cal.info, ArmRemover(silhouette, cal.background)(frame.image, frame.joint_state).image)
        np.testing.assert_array_equal(perception.robot_image(frame, puck_cell=Cell(5, 3)), today)
        check = perception.last_check
        assert check.camera_residual_px < 0.5 and check.corrections == ()
        assert not perception.camera_watch.moved and perception.camera is cal


@pytest.mark.parametrize("move", ["camera-shift=0.003", "camera-tilt=1.5"])
def test_a_moved_camera_is_followed_and_its_images_stay_in_the_calibrated_view(calibrated, ws, move):
    folder, unmoved = calibrated
    with open_driver(f"sim+kinematic+perturb={move}", calibration_dir=folder) as driver:
        driver.reset_puck(Cell(4, 3))
        observation = driver.observe()
        perception = driver.perception
        (correction,) = observation.check.corrections
        assert correction["kind"] == "camera-pose" and observation.check.camera_residual_px < 1.0
        assert perception.camera.pose is perception.camera_watch.pose is not driver.calibration.pose
        region = _grid_region(ws, driver.calibration)
        moved_raw = undistort(driver.calibration.info, driver.hardware.camera_frame().image)
        registered = np.abs(observation.image[region].astype(int) - unmoved[region]).mean()
        unregistered = np.abs(moved_raw[region].astype(int) - unmoved[region]).mean()
        assert registered < 0.2 * unregistered and registered < 1.0, (registered, unregistered)
        for cell in (Cell(4, 3), Cell(0, 0), Cell(14, 8), Cell(10, 6)):
            driver.reset_puck(cell)
            sighting = driver.locate_puck()
            assert sighting.found and sighting.cell == cell, sighting.detail
        assert driver.observe().check.corrections == ()  # said once, in the view that corrected it
