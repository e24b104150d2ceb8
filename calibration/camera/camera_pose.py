"""The camera's pose in the robot base frame, and projection of base-frame points to pixels.

The pose is that of the OpenCV optical frame (x right, y down, z forward) in the base frame,
kept in a small YAML file of its own beside the camera_info:

    parent_frame: base
    child_frame: overhead_optical
    translation: [x, y, z]          # metres, the optical centre in the base frame
    rotation: [[...], [...], [...]] # rotation matrix, optical frame -> base frame
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import yaml

from lfp_baxter.calibration.camera.camera_info import (
    CameraInfo,
    load_yaml_mapping,
    read_text,
)
from lfp_baxter.core.atomic_files import write_text_atomic


class CameraPoseError(ValueError):
    """A pose file or value that is not a rigid transform; the message names the problem."""


@dataclass(frozen=True)
class CameraPose:
    rotation_base_from_optical: np.ndarray  # 3 x 3, proper rotation
    position: np.ndarray  # optical centre in the base frame, metres
    parent_frame: str = "base"
    child_frame: str = "camera_optical"

    def __post_init__(self) -> None:
        r = np.asarray(self.rotation_base_from_optical, dtype=float)
        t = np.asarray(self.position, dtype=float).ravel()
        if r.shape != (3, 3) or not np.all(np.isfinite(r)):
            raise CameraPoseError(f"rotation must be a finite 3 x 3 matrix, got shape {r.shape}")
        if not np.allclose(r.T @ r, np.eye(3), atol=1e-6) or np.linalg.det(r) <= 0:
            raise CameraPoseError("rotation must be orthonormal with determinant +1")
        if t.shape != (3,) or not np.all(np.isfinite(t)):
            raise CameraPoseError(f"position must be 3 finite numbers, got {t.tolist()}")
        object.__setattr__(self, "rotation_base_from_optical", r)
        object.__setattr__(self, "position", t)

    @classmethod
    def from_opencv(cls, rvec, tvec, **frames) -> CameraPose:
        """From solvePnP's (rvec, tvec), which map base-frame points into the optical frame."""
        r_optical_from_base, _ = cv2.Rodrigues(np.asarray(rvec, dtype=float).reshape(3, 1))
        t = np.asarray(tvec, dtype=float).reshape(3)
        return cls(r_optical_from_base.T, -r_optical_from_base.T @ t, **frames)

    def to_opencv(self) -> tuple[np.ndarray, np.ndarray]:
        """(rvec, tvec) mapping base-frame points into the optical frame, as OpenCV wants them."""
        r_optical_from_base = self.rotation_base_from_optical.T
        rvec, _ = cv2.Rodrigues(r_optical_from_base)
        return rvec.ravel(), -r_optical_from_base @ self.position

    def to_optical(self, points_base) -> np.ndarray:
        """Base-frame points (N x 3) in the optical frame."""
        return (np.atleast_2d(np.asarray(points_base, dtype=float)) - self.position) @ self.rotation_base_from_optical

    def to_yaml(self) -> str:
        return yaml.safe_dump({
            "parent_frame": self.parent_frame, "child_frame": self.child_frame,
            "translation": [float(v) for v in self.position],
            "rotation": [[float(v) for v in row] for row in self.rotation_base_from_optical],
        }, sort_keys=False)

    @classmethod
    def from_yaml(cls, text: str, source: str = "camera pose") -> CameraPose:
        data = load_yaml_mapping(text, source, CameraPoseError, ("translation", "rotation"))
        try:
            return cls(np.asarray(data["rotation"], dtype=float), np.asarray(data["translation"], dtype=float),
                       parent_frame=str(data.get("parent_frame", "base")),
                       child_frame=str(data.get("child_frame", "camera_optical")))
        except (CameraPoseError, ValueError, TypeError) as exc:
            raise CameraPoseError(f"{source}: {exc}") from None


def project(info: CameraInfo, pose: CameraPose, points_base) -> np.ndarray:
    """Pixel coordinates (N x 2) of base-frame points, with the camera's distortion.

    Raises CameraPoseError if a point lies behind the camera (its projection would be meaningless).
    """
    points = np.atleast_2d(np.asarray(points_base, dtype=float))
    if np.any(pose.to_optical(points)[:, 2] <= 0):
        raise CameraPoseError("a point lies behind the camera")
    rvec, tvec = pose.to_opencv()
    if info.distortion_model == "equidistant":  # the fisheye model has its own projection
        pixels, _ = cv2.fisheye.projectPoints(points.reshape(-1, 1, 3), rvec, tvec, info.K, info.D)
    else:
        pixels, _ = cv2.projectPoints(points.reshape(-1, 1, 3), rvec, tvec, info.K, info.D)
    return pixels.reshape(-1, 2)


def read_camera_pose(path: str | os.PathLike) -> CameraPose:
    return CameraPose.from_yaml(read_text(path, CameraPoseError), source=str(path))


def write_camera_pose(path: str | os.PathLike, pose: CameraPose) -> Path:
    return write_text_atomic(path, pose.to_yaml())



def workspace_camera(camera) -> tuple[CameraInfo, CameraPose]:
    """The ideal (undistorted) camera a workspace config describes (``lfp_baxter.robots.workspace.CameraConfig``)."""
    info = CameraInfo(width=camera.width, height=camera.height, K=camera.intrinsics, camera_name="overhead")
    return info, CameraPose(camera.rotation_base_from_optical, camera.position, child_frame="overhead_optical")
