"""Calibrating the overhead camera's pose from one image of the empty grid, against the sim's true camera."""

import cv2
import mujoco
import numpy as np
import pytest

from lfp_baxter.calibration.camera.camera_pose import CameraPose, workspace_camera
from lfp_baxter.calibration.camera.grid_detection import GridNotFoundError, detect_grid_intersections
from lfp_baxter.calibration.camera.pose_estimation import calibrate_pose
from lfp_baxter.drivers.mujoco_sim import MujocoSimDriver, SimConfig
from lfp_baxter.core.grid import Cell


@pytest.fixture(scope="module")
def sim():
    with MujocoSimDriver(SimConfig(motion="kinematic")) as driver:
        driver.reset_puck(Cell(7, 4))
        yield driver


def _pose_errors(found: CameraPose, true: CameraPose) -> tuple[float, float]:
    """(position error in mm, rotation error in degrees)."""
    relative = found.rotation_base_from_optical.T @ true.rotation_base_from_optical
    angle = np.degrees(np.linalg.norm(cv2.Rodrigues(relative)[0]))
    return 1000 * float(np.linalg.norm(found.position - true.position)), float(angle)


def test_detected_crossings_are_where_the_true_camera_sees_them(sim):
    image = sim.render("without-robot", antialias=True)
    found = detect_grid_intersections(image)
    expected = sim.workspace.camera.project(sim.workspace.grid_line_intersections().reshape(-1, 3))
    errors = np.linalg.norm(found.points.reshape(-1, 2) - expected, axis=1)
    assert found.points.shape == (10, 16, 2)
    assert errors.max() < 0.5, errors.max()  # sub-pixel, every one of the 160 crossings


def test_pose_from_the_true_camera_within_2_mm_and_0_2_degrees(sim):
    info, true_pose = workspace_camera(sim.workspace.camera)
    result = calibrate_pose(sim.render("without-robot", antialias=True), info, sim.workspace)
    position_mm, angle_deg = _pose_errors(result.pose, true_pose)
    assert position_mm <= 2.0 and angle_deg <= 0.2, (position_mm, angle_deg)
    assert result.reprojection_rms_px <= 0.5 and result.points == 160


def test_pose_survives_image_noise(sim):
    info, true_pose = workspace_camera(sim.workspace.camera)
    rng = np.random.default_rng(0)
    noisy = np.clip(sim.render("without-robot", antialias=True) + rng.normal(0, 4.0, (info.height, info.width, 3)), 0, 255).astype(np.uint8)
    result = calibrate_pose(noisy, info, sim.workspace)
    position_mm, angle_deg = _pose_errors(result.pose, true_pose)
    assert position_mm <= 2.0 and angle_deg <= 0.2 and result.reprojection_rms_px <= 0.5


def test_a_shifted_camera_is_found_where_it_moved(sim):
    model, data = sim.scene.model, sim.data
    camera = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, "overhead")
    original = model.cam_pos[camera].copy()
    shift = np.array([0.03, -0.02, 0.04])
    info, nominal = workspace_camera(sim.workspace.camera)
    try:
        model.cam_pos[camera] = original + shift
        mujoco.mj_kinematics(model, data)
        mujoco.mj_camlight(model, data)
        result = calibrate_pose(sim.render("without-robot", antialias=True), info, sim.workspace)
        moved_position = data.cam_xpos[camera].copy()  # where the sim now renders from
    finally:
        model.cam_pos[camera] = original
        mujoco.mj_kinematics(model, data)
        mujoco.mj_camlight(model, data)
    assert np.allclose(moved_position, nominal.position + shift)  # the camera hangs from the world
    moved = CameraPose(nominal.rotation_base_from_optical, moved_position)
    position_mm, angle_deg = _pose_errors(result.pose, moved)
    assert position_mm <= 2.0 and angle_deg <= 0.2, (position_mm, angle_deg)
    assert _pose_errors(result.pose, nominal)[0] > 40  # it did move, and calibration saw it


def test_an_image_without_the_grid_is_refused(sim):
    info, _ = workspace_camera(sim.workspace.camera)
    table = np.full((info.height, info.width, 3), (120, 100, 80), np.uint8)
    with pytest.raises(GridNotFoundError, match="found 0 horizontal and 0 vertical"):
        calibrate_pose(table, info, sim.workspace)
    half = sim.render("without-robot", antialias=True).copy()
    half[:, info.width // 2 :] = (120, 100, 80)  # the grid's right half out of view
    with pytest.raises(GridNotFoundError, match="expected 10 and 16"):
        calibrate_pose(half, info, sim.workspace)
    with pytest.raises(ValueError, match="camera_info says 640 x 480"):
        calibrate_pose(half[:240], info, sim.workspace)


def test_pixels_to_ignore_are_painted_over_and_the_pose_still_found(sim):
    info, true_pose = workspace_camera(sim.workspace.camera)
    image = sim.render("without-robot", antialias=True).copy()
    image[150:330, 250:330] = 255  # a bright bar across the grid (an arm): its edges are no lines
    ignore = np.zeros(image.shape[:2], bool)
    ignore[145:335, 245:335] = True
    result = calibrate_pose(image, info, sim.workspace, ignore=ignore)
    position_mm, rotation_deg = _pose_errors(result.pose, true_pose)
    assert position_mm < 2.0 and rotation_deg < 0.2
    with pytest.raises(GridNotFoundError, match="every pixel of the image is to be ignored"):
        calibrate_pose(image, info, sim.workspace, ignore=np.ones(image.shape[:2], bool))
    with pytest.raises(ValueError, match="480 x 640 bool mask"):
        calibrate_pose(image, info, sim.workspace, ignore=np.ones((4, 4), bool))
