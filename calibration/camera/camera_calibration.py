"""One calibrated overhead camera: intrinsics, pose, and the empty scene behind the robot.

``calibrate_camera`` turns a capture of the empty workspace into a ``CameraCalibration``; ``save``
writes it as one folder, whole or not at all, and ``load`` reads it back:

    camera_info.yaml   ROS camera_info (image size, K, D, R, P)
    camera_pose.yaml   the optical frame's pose in the robot base frame
    background.png     the empty scene, for arm removal
    calibration.json   how well the pose fits: reprojection error over the grid's crossings

This is what ``lfp calibrate`` writes and what the drivers read; the grid's corners in the image
(the learning side's view) follow from it, so no crop is configured anywhere.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from lfp_baxter.calibration.camera.camera_info import (
    CameraInfo,
    read_camera_info,
    read_text,
    write_camera_info,
)
from lfp_baxter.calibration.camera.camera_pose import CameraPose, read_camera_pose, write_camera_pose
from lfp_baxter.calibration.camera.pose_estimation import calibrate_pose
from lfp_baxter.calibration.camera.table_view import grid_corners_px
from lfp_baxter.core.atomic_files import atomic_folder, fsync_file, write_json_atomic

FILES = ("camera_info.yaml", "camera_pose.yaml", "background.png", "calibration.json")


class CalibrationError(ValueError):
    """A calibration folder that is missing, incomplete or does not fit the camera; says which."""


@dataclass(frozen=True)
class CameraCalibration:
    info: CameraInfo
    pose: CameraPose
    background: np.ndarray  # H x W x 3 uint8, the empty scene as the camera's frames show it
    reprojection_rms_px: float
    reprojection_max_px: float
    points: int  # grid crossings the pose was fitted to

    def __post_init__(self) -> None:
        expected = (self.info.height, self.info.width, 3)
        if self.background.shape != expected or self.background.dtype != np.uint8:
            raise CalibrationError(f"the background must be a {expected} uint8 image, got "
                                   f"{self.background.shape} {self.background.dtype}")

    def grid_corners_px(self, workspace) -> np.ndarray:
        """The grid's outer corners in the (undistorted) image: where the learning side's view is."""
        return grid_corners_px(self.info, self.pose, workspace)

    def camera_description(self, workspace, source: str) -> dict:
        """The camera as a driver's ``describe()["camera"]`` gives it, stored with every episode:
        intrinsics, pose, where the calibration came from, and where the grid is in the image."""
        return {"width": self.info.width, "height": self.info.height, "K": self.info.K.tolist(),
                "D": self.info.D.tolist(), "distortion_model": self.info.distortion_model,
                "position_m": self.pose.position.tolist(),
                "rotation_base_from_optical": self.pose.rotation_base_from_optical.tolist(),
                "calibration": {"source": source, **self.report()},
                # where the learning side finds the grid in the image
                "grid_corners_px": self.grid_corners_px(workspace).tolist()}

    def report(self) -> dict:
        return {"reprojection_rms_px": self.reprojection_rms_px, "reprojection_max_px": self.reprojection_max_px,
                "points": self.points, "camera_position_m": self.pose.position.tolist()}

    def save(self, folder: str | os.PathLike) -> Path:
        """Write the calibration into ``folder``, replacing what was there only once all is written."""
        folder = Path(folder)
        with atomic_folder(folder) as staging:
            write_camera_info(staging / "camera_info.yaml", self.info)
            write_camera_pose(staging / "camera_pose.yaml", self.pose)
            if not cv2.imwrite(str(staging / "background.png"), cv2.cvtColor(self.background, cv2.COLOR_RGB2BGR)):
                raise CalibrationError(f"could not write {staging / 'background.png'}")
            fsync_file(staging / "background.png")
            write_json_atomic(staging / "calibration.json", self.report())
        return folder

    @classmethod
    def load(cls, folder: str | os.PathLike) -> CameraCalibration:
        folder = Path(folder)
        missing = [name for name in FILES if not (folder / name).is_file()]
        if missing:
            raise CalibrationError(f"{folder} is not a camera calibration (run `lfp calibrate`): "
                                   f"missing {', '.join(missing)}")
        info = read_camera_info(folder / "camera_info.yaml")
        pose = read_camera_pose(folder / "camera_pose.yaml")
        image = cv2.imread(str(folder / "background.png"), cv2.IMREAD_COLOR)
        if image is None:
            raise CalibrationError(f"{folder / 'background.png'}: not a readable image")
        try:
            report = json.loads(read_text(folder / "calibration.json", CalibrationError))
            fit = (float(report["reprojection_rms_px"]), float(report["reprojection_max_px"]), int(report["points"]))
        except (ValueError, KeyError, TypeError) as exc:
            raise CalibrationError(f"{folder / 'calibration.json'}: not a calibration report ({exc})") from None
        return cls(info, pose, cv2.cvtColor(image, cv2.COLOR_BGR2RGB), *fit)


def calibrate_camera(grid_image: np.ndarray, background: np.ndarray, info: CameraInfo, workspace) -> CameraCalibration:
    """The camera's pose from an image of the empty grid (``info``: its intrinsics), kept together
    with the background for arm removal. Raises ``GridNotFoundError`` if the grid is not in view."""
    fit = calibrate_pose(grid_image, info, workspace)
    return CameraCalibration(info, fit.pose, np.ascontiguousarray(background, dtype=np.uint8),
                             fit.reprojection_rms_px, fit.reprojection_max_px, fit.points)
