"""How the table looks from one camera pose in the image of another: the table plane's homography.

When the camera has moved, what lies on the table (the grid, the puck's footprint, the empty
table's background) appears in the new view where the plane-to-image homographies of the two
poses put it. ``table_plane_change`` is that map between undistorted images; ``carry_frame``
applies it to the camera's own (possibly distorted) frames, ``register`` to undistorted ones.
Only the table plane maps exactly: what stands above it (the arm) is not carried, but drawn
anew for the pose it is seen from.
"""

from __future__ import annotations

import cv2
import numpy as np

from lfp_baxter.calibration.camera.camera_info import CameraInfo
from lfp_baxter.calibration.camera.camera_pose import CameraPose
from lfp_baxter.calibration.camera.table_view import table_homography


def table_plane_change(info: CameraInfo, from_pose: CameraPose, to_pose: CameraPose, table_z: float) -> np.ndarray:
    """H (3 x 3): an undistorted pixel of the table seen from ``from_pose`` -> where ``to_pose`` sees it."""
    h = table_homography(info, to_pose, table_z) @ np.linalg.inv(table_homography(info, from_pose, table_z))
    return h / h[2, 2]


def register(image: np.ndarray, change: np.ndarray, fill: np.ndarray) -> np.ndarray:
    """The undistorted ``image`` carried by ``change`` (``table_plane_change``) into the other view;
    what the image does not show is taken from ``fill`` (that view's image of the same size)."""
    height, width = fill.shape[:2]
    return cv2.warpPerspective(image, change, (width, height), dst=fill.copy(), flags=cv2.INTER_LINEAR,
                               borderMode=cv2.BORDER_TRANSPARENT)


def carry_frame(info: CameraInfo, image: np.ndarray, from_pose: CameraPose, to_pose: CameraPose,
                table_z: float) -> np.ndarray:
    """A camera frame taken from ``from_pose`` (lens distortion and all) as the same camera at
    ``to_pose`` would take it, the table plane carried exactly (the edges: the nearest pixel)."""
    change = table_plane_change(info, from_pose, to_pose, table_z)
    if not info.is_distorted:
        return cv2.warpPerspective(image, change, (info.width, info.height), flags=cv2.INTER_LINEAR,
                                   borderMode=cv2.BORDER_REPLICATE)
    # Each pixel of the new frame: undistorted, carried back to the old view, distorted there.
    u, v = np.meshgrid(np.arange(info.width, dtype=np.float64), np.arange(info.height, dtype=np.float64))
    pixels = np.stack([u.ravel(), v.ravel()], axis=1).reshape(-1, 1, 2)
    fisheye = info.distortion_model == "equidistant"
    undistort_points = cv2.fisheye.undistortPoints if fisheye else cv2.undistortPoints
    ideal = undistort_points(pixels, info.K, info.D, P=info.K).reshape(-1, 2)
    back = cv2.perspectiveTransform(ideal.reshape(-1, 1, 2), np.linalg.inv(change)).reshape(-1, 2)
    rays = np.column_stack([(back - info.K[:2, 2]) / np.diag(info.K)[:2], np.ones(len(back))])
    project_points = cv2.fisheye.projectPoints if fisheye else cv2.projectPoints
    source, _ = project_points(rays.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), info.K, info.D)
    maps = source.reshape(info.height, info.width, 2).astype(np.float32)
    return cv2.remap(image, maps[..., 0], maps[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
