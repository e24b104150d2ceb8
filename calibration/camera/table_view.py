"""From a calibrated camera to the table plane: the grid's corners in the image and the homography.

The learning side's view (``lfp_baxter.lfp.observation.grid_view.GridView``) rectifies the overhead image to exactly the
grid from the grid's four outer corners in the image; here they come from the calibrated pose,
so a camera that moved and was recalibrated gives the same view. Perspective only: an image from
a distorted camera must be undistorted (``undistort``) before the homography applies.
"""

from __future__ import annotations

import cv2
import numpy as np

from lfp_baxter.calibration.camera.camera_info import CameraInfo
from lfp_baxter.calibration.camera.camera_pose import CameraPose, project


def grid_corners_px(info: CameraInfo, pose: CameraPose, workspace) -> np.ndarray:
    """The grid's outer corners in the (undistorted) image, bottom-left, bottom-right, top-right,
    top-left as the camera sees it (``lfp_baxter.robots.workspace.Workspace.grid_corners_xy``'s order)."""
    corners = np.column_stack([workspace.grid_corners_xy(), np.full(4, workspace.table_top_z)])
    ideal = CameraInfo(width=info.width, height=info.height, K=info.K, camera_name=info.camera_name)
    return project(ideal, pose, corners)


def table_homography(info: CameraInfo, pose: CameraPose, table_z: float) -> np.ndarray:
    """H (3 x 3) mapping table-plane points (x, y, 1) in the base frame to undistorted pixels."""
    r_optical_from_base = pose.rotation_base_from_optical.T
    t = -r_optical_from_base @ pose.position
    # A point (x, y, z0) maps to K (r1 x + r2 y + (r3 z0 + t)): a plane-to-image homography.
    columns = np.column_stack([r_optical_from_base[:, 0], r_optical_from_base[:, 1],
                               r_optical_from_base[:, 2] * table_z + t])
    h = info.K @ columns
    return h / h[2, 2]


def undistort(info: CameraInfo, image: np.ndarray) -> np.ndarray:
    """The image as the same camera without lens distortion would take it (same K)."""
    if not info.is_distorted:
        return image
    if info.distortion_model == "equidistant":
        return cv2.fisheye.undistortImage(image, info.K, info.D, Knew=info.K)
    return cv2.undistort(image, info.K, info.D)
