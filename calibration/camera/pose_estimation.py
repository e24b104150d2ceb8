"""The overhead camera's pose from one image of the empty grid (OpenCV solvePnP, then refinement).

The grid's line crossings are found in the image (:mod:`lfp_baxter.calibration.camera.grid_detection`), matched
one to one to their known places on the table (the workspace config), and the pose is solved for
with the camera's intrinsics: IPPE for the planar start, Levenberg-Marquardt to refine it.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from lfp_baxter.calibration.camera.camera_info import CameraInfo
from lfp_baxter.calibration.camera.camera_pose import CameraPose, project
from lfp_baxter.calibration.camera.grid_detection import GridNotFoundError, detect_grid_intersections


@dataclass(frozen=True)
class PoseCalibration:
    pose: CameraPose
    reprojection_rms_px: float
    reprojection_max_px: float
    points: int


def calibrate_pose(image: np.ndarray, info: CameraInfo, workspace, ignore: np.ndarray | None = None) -> PoseCalibration:
    """The camera's pose in the base frame from an image of the empty grid.

    ``workspace``: a ``lfp_baxter.robots.workspace.Workspace`` (the grid's geometry on the table).
    ``ignore``: pixels (H x W bool) that may hide the grid (the arm, the puck, a hand): painted
    the table's colour first, so that they break the lines they cross and add none.
    Raises ``GridNotFoundError`` if the grid is not (wholly) in view.
    """
    if image.shape[:2] != (info.height, info.width):
        raise ValueError(f"the image is {image.shape[1]} x {image.shape[0]} but the camera_info says "
                         f"{info.width} x {info.height}")
    if ignore is not None:
        image = _painted_over(image, ignore)
    found = detect_grid_intersections(image, workspace.grid)
    object_points = workspace.grid_line_intersections().reshape(-1, 3)
    image_points = found.points.reshape(-1, 2)
    ok, rvec, tvec = cv2.solvePnP(object_points, image_points, info.K, info.D, flags=cv2.SOLVEPNP_IPPE)
    if not ok:
        raise ValueError("solvePnP found no pose for the detected grid")
    rvec, tvec = cv2.solvePnPRefineLM(object_points, image_points, info.K, info.D, rvec, tvec)
    pose = CameraPose.from_opencv(rvec, tvec, child_frame=f"{info.camera_name}_optical")
    errors = np.linalg.norm(project(info, pose, object_points) - image_points, axis=1)
    return PoseCalibration(pose, float(np.sqrt(np.mean(errors**2))), float(errors.max()), len(errors))


def _painted_over(image: np.ndarray, ignore: np.ndarray) -> np.ndarray:
    """``image`` with the ``ignore`` pixels given the median colour of the rest (mostly the table)."""
    if ignore.shape != image.shape[:2] or ignore.dtype != bool:
        raise ValueError(f"the pixels to ignore must be an {image.shape[0]} x {image.shape[1]} bool mask, got "
                         f"{ignore.shape} {ignore.dtype}")
    rest = image[~ignore]
    if not len(rest):
        raise GridNotFoundError("every pixel of the image is to be ignored: no grid can be seen")
    painted = image.copy()
    painted[ignore] = np.median(rest, axis=0).astype(np.uint8)
    return painted
