"""The camera's pose in the base frame, its YAML file, and projection with distortion."""

import cv2
import numpy as np
import pytest

from lfp_baxter.calibration.camera.camera_info import CameraInfo
from lfp_baxter.calibration.camera.camera_pose import (
    CameraPose,
    CameraPoseError,
    project,
    read_camera_pose,
    workspace_camera,
    write_camera_pose,
)


def _random_pose(rng) -> CameraPose:
    rotation, _ = cv2.Rodrigues(rng.normal(size=3))
    return CameraPose(rotation, rng.normal(size=3), child_frame="overhead_optical")


def test_opencv_round_trip_and_frames():
    rng = np.random.default_rng(0)
    for _ in range(20):
        pose = _random_pose(rng)
        again = CameraPose.from_opencv(*pose.to_opencv())
        assert np.allclose(again.rotation_base_from_optical, pose.rotation_base_from_optical, atol=1e-12)
        assert np.allclose(again.position, pose.position, atol=1e-12)
        assert np.allclose(pose.to_optical(pose.position), 0.0, atol=1e-12)  # the optical centre


def test_projection_agrees_with_the_workspace_camera(ws):
    info, pose = workspace_camera(ws.camera)
    assert np.allclose(project(info, pose, ws.camera.position + [[0.1, 0.2, -1.0]]),
                       ws.camera.project(ws.camera.position + [[0.1, 0.2, -1.0]]), atol=1e-9)
    corners = np.column_stack([ws.grid_corners_xy(), np.full(4, ws.table_top_z)])
    assert np.allclose(project(info, pose, corners), ws.grid_image_corners(), atol=1e-9)


def test_distortion_moves_points_and_undistortion_brings_them_back(ws):
    ideal, pose = workspace_camera(ws.camera)
    distorted = CameraInfo(width=ideal.width, height=ideal.height, K=ideal.K, D=[0.08, -0.02, 0.0, 0.0, 0.0])
    corners = np.column_stack([ws.grid_corners_xy(), np.full(4, ws.table_top_z)])
    straight, bent = project(ideal, pose, corners), project(distorted, pose, corners)
    assert np.all(np.linalg.norm(bent - straight, axis=1) > 0.5)  # the corners lie off-axis: they move
    undone = cv2.undistortPoints(bent.reshape(-1, 1, 2), distorted.K, distorted.D, P=distorted.K).reshape(-1, 2)
    assert np.allclose(undone, straight, atol=1e-3)


def test_pose_file_round_trip(tmp_path):
    pose = _random_pose(np.random.default_rng(1))
    again = read_camera_pose(write_camera_pose(tmp_path / "overhead_pose.yaml", pose))
    assert np.array_equal(again.rotation_base_from_optical, pose.rotation_base_from_optical)
    assert np.array_equal(again.position, pose.position)
    assert (again.parent_frame, again.child_frame) == ("base", "overhead_optical")


def test_bad_poses_are_refused(tmp_path):
    with pytest.raises(CameraPoseError, match="orthonormal"):
        CameraPose(np.diag([1.0, 1.0, 2.0]), np.zeros(3))
    with pytest.raises(CameraPoseError, match="determinant"):
        CameraPose(np.diag([1.0, 1.0, -1.0]), np.zeros(3))
    with pytest.raises(CameraPoseError, match="position must be 3 finite"):
        CameraPose(np.eye(3), [0.0, np.nan, 1.0])
    (tmp_path / "p.yaml").write_text("translation: [0, 0, 1]\n")
    with pytest.raises(CameraPoseError, match="missing rotation"):
        read_camera_pose(tmp_path / "p.yaml")
    with pytest.raises(CameraPoseError, match="cannot read"):
        read_camera_pose(tmp_path / "none.yaml")
    info = CameraInfo(width=64, height=48, K=[[50, 0, 31.5], [0, 50, 23.5], [0, 0, 1]])
    with pytest.raises(CameraPoseError, match="behind the camera"):
        project(info, CameraPose(np.eye(3), np.zeros(3)), [[0.0, 0.0, -1.0]])


def test_the_equidistant_model_projects_like_opencvs_fisheye(ws):
    ideal, pose = workspace_camera(ws.camera)
    fisheye = CameraInfo(width=ideal.width, height=ideal.height, K=ideal.K, D=[0.05, 0.01, 0.0, 0.0],
                         distortion_model="equidistant")
    corners = np.column_stack([ws.grid_corners_xy(), np.full(4, ws.table_top_z)])
    rvec, tvec = pose.to_opencv()
    expected, _ = cv2.fisheye.projectPoints(corners.reshape(-1, 1, 3), rvec, tvec, fisheye.K, fisheye.D)
    assert np.allclose(project(fisheye, pose, corners), expected.reshape(-1, 2))
    assert not np.allclose(project(fisheye, pose, corners), project(ideal, pose, corners), atol=0.5)
