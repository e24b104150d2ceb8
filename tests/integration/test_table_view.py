"""The table plane seen through a calibrated camera: grid corners, homography, undistortion,
and the rectified grid view after the camera moved and was recalibrated."""

import cv2
import mujoco
import numpy as np
import pytest

from lfp_baxter.calibration.camera.camera_info import CameraInfo
from lfp_baxter.calibration.camera.camera_pose import project, workspace_camera
from lfp_baxter.calibration.camera.pose_estimation import calibrate_pose
from lfp_baxter.calibration.camera.table_view import grid_corners_px, table_homography, undistort
from lfp_baxter.drivers.mujoco_sim import MujocoSimDriver, SimConfig
from lfp_baxter.core.grid import Cell
from lfp_baxter.lfp.observation.grid_view import GridView


def test_corners_and_homography_agree_with_the_workspace_camera(ws):
    info, pose = workspace_camera(ws.camera)
    assert np.allclose(grid_corners_px(info, pose, ws), ws.grid_image_corners(), atol=1e-9)
    h = table_homography(info, pose, ws.table_top_z)
    xy1 = np.column_stack([ws.grid_corners_xy(), np.ones(4)])
    mapped = xy1 @ h.T
    assert np.allclose(mapped[:, :2] / mapped[:, 2:], ws.grid_image_corners(), atol=1e-9)


def test_undistortion_puts_points_where_the_ideal_camera_sees_them(ws):
    ideal, pose = workspace_camera(ws.camera)
    bent = CameraInfo(width=ideal.width, height=ideal.height, K=ideal.K, D=[-0.15, 0.05, 0.0, 0.0, 0.0])
    points = ws.grid_line_intersections()[::3, ::3].reshape(-1, 3)
    image = np.zeros((ideal.height, ideal.width, 3), np.uint8)
    for u, v in project(bent, pose, points):
        cv2.circle(image, (round(u * 16), round(v * 16)), 5 * 16, (255, 255, 255), -1, cv2.LINE_AA, 4)
    straight = undistort(bent, image)
    for (u, v) in project(ideal, pose, points):
        patch = straight[int(v) - 8 : int(v) + 9, int(u) - 8 : int(u) + 9, 0].astype(float)
        yy, xx = np.mgrid[int(v) - 8 : int(v) + 9, int(u) - 8 : int(u) + 9]
        centre = ((xx * patch).sum() / patch.sum(), (yy * patch).sum() / patch.sum())
        assert np.hypot(centre[0] - u, centre[1] - v) < 0.5
    assert undistort(ideal, image) is image  # nothing to undo


@pytest.fixture(scope="module")
def sim():
    with MujocoSimDriver(SimConfig(motion="kinematic")) as driver:
        yield driver


def test_a_moved_and_recalibrated_camera_gives_the_same_grid_view(sim):
    info, _ = workspace_camera(sim.workspace.camera)
    model, data = sim.scene.model, sim.data
    camera = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, "overhead")
    original = model.cam_pos[camera].copy()

    # Antialiased renders throughout: without multisampling the sim's thin grid lines alias, and
    # differently from another camera position, whatever the calibration.
    def calibrated_view(cell):
        sim.reset_puck(cell)
        calibration = calibrate_pose(sim.render("without-robot", antialias=True), info, sim.workspace)
        view = GridView(tuple(map(tuple, grid_corners_px(info, calibration.pose, sim.workspace))), 36, 60)
        return view(sim.render("without-robot", antialias=True))

    try:
        before = calibrated_view(Cell(3, 2))
        nominal_view = GridView(tuple(map(tuple, sim.workspace.grid_image_corners())), 36, 60)
        model.cam_pos[camera] = original + [0.03, -0.02, 0.04]
        mujoco.mj_kinematics(model, data)
        mujoco.mj_camlight(model, data)
        after = calibrated_view(Cell(3, 2))
        stale = nominal_view(sim.render("without-robot", antialias=True))  # the old crop on the moved camera's image
    finally:
        model.cam_pos[camera] = original
        mujoco.mj_kinematics(model, data)
        mujoco.mj_camlight(model, data)
    agree = np.abs(after - before).mean()
    assert agree < 0.015, agree  # mean absolute difference in [0, 1] units; measured 0.0085
    assert np.abs(stale - before).mean() > 5 * agree  # without recalibration the view moves
