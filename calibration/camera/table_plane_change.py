"""How the table looks from one camera pose in the image of another: the table plane's homography.

When the camera has moved, what lies on the table (the grid, the puck's footprint, the empty
table's background) appears in the new view where the plane-to-image homographies of the two
poses put it. ``table_plane_change`` is that map between undistorted images; ``carry_frame``
applies it to the camera's own (possibly distorted) frames, ``register`` to undistorted ones,
and ``ViewRegistration`` carries what differs from the empty table.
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


MATCH_TOLERANCE = 12  # grey levels past its neighbourhood's range a pixel may differ from the empty table's


class ViewRegistration:
    """Undistorted images of the moved camera carried into the calibrated camera's view.

    Resampling blurs the grid's thin lines, and a pose found again is right to a fraction of a
    pixel, not exactly: carried as it is, every line would differ from the calibrated view's
    empty scene. So only what differs from the empty table is carried: a pixel that lies within
    its 3 x 3 neighbourhood's range in the empty scene as the moved camera sees it (widened by
    ``MATCH_TOLERANCE``, and upwards by half the range, for a line's lowered peak) shows the
    calibrated empty scene; the rest (the puck, a hand) the frame.
    """

    def __init__(self, change: np.ndarray, empty_here: np.ndarray, empty_there: np.ndarray) -> None:
        """``change``: undistorted pixels here -> there (``table_plane_change``); ``empty_here``,
        ``empty_there``: the empty scene, undistorted, in this view and in the calibrated one."""
        box = np.ones((3, 3), np.uint8)
        self.change, self.empty_there = change, empty_there
        low, high = cv2.erode(empty_here, box).astype(np.int16), cv2.dilate(empty_here, box).astype(np.int16)
        self._low = np.clip(low - MATCH_TOLERANCE, 0, 255).astype(np.uint8)
        # resampling lowers a thin line's peak: a sharp line may stand above the blurred one's
        self._high = np.clip(high + MATCH_TOLERANCE + (high - low) // 2, 0, 255).astype(np.uint8)
        self._grow = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (5, 5))  # a changed pixel's soft rim

    def __call__(self, image: np.ndarray) -> np.ndarray:
        changed = cv2.dilate(255 - cv2.inRange(image, self._low, self._high), self._grow)
        height, width = self.empty_there.shape[:2]
        there = cv2.warpPerspective(changed, self.change, (width, height), flags=cv2.INTER_NEAREST)
        out = self.empty_there.copy()
        # only what changed is resampled: the rest is the calibrated view's empty scene as it is
        carried = cv2.warpPerspective(image, self.change, (width, height), flags=cv2.INTER_LINEAR,
                                      borderMode=cv2.BORDER_CONSTANT)
        cv2.copyTo(carried, there, out)
        return out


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
