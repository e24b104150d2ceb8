"""What the robot makes of its camera: the robot's image and where the puck lies in it.

One frame's way from the camera to the learning side: the camera's frame (the robot in view)
has the arm removed by the robot model posed at the frame's joint state and the calibrated
camera, the removed pixels filled from the background captured at calibration
(``calibration.arm_removal``); then lens distortion is undone. The puck is located in that image
(``calibration.puck_locator``), and the planner asks here whether a pose of the arm would leave
the puck in view (``calibration.puck_visibility``). Every backend shares this, so a real robot's
images are made exactly as the simulation's.
"""

from __future__ import annotations

import numpy as np

from calibration.arm_removal import DEFAULT_MARGIN_PX, ArmRemover
from calibration.camera_calibration import CameraCalibration
from calibration.puck_locator import PuckLocator, PuckSighting
from calibration.puck_visibility import PuckVisibility
from calibration.robot_silhouette import RobotSilhouette
from calibration.table_view import undistort
from core.grid import Cell
from core.types import JointState
from drivers.hardware import CameraFrame

__all__ = ["Perception"]


class Perception:
    """The calibrated camera's pipeline. ``remove_arm`` False: the frames show no robot (the
    simulation's oracle camera), so nothing is removed."""

    def __init__(self, calibration: CameraCalibration, workspace, remove_arm: bool = True,
                 margin_px: int = DEFAULT_MARGIN_PX) -> None:
        self.calibration = calibration
        self.remove_arm = bool(remove_arm)
        silhouette = RobotSilhouette(calibration.info, calibration.pose, workspace.table_top_corners())
        self.arm_remover = ArmRemover(silhouette, calibration.background, margin_px)
        self.locator = PuckLocator(calibration, workspace)
        self.visibility = PuckVisibility(self.arm_remover, calibration, workspace)
        self._last: tuple[object, np.ndarray] | None = None  # (frame key, robot image)

    def robot_image(self, frame: CameraFrame) -> np.ndarray:
        """The frame with the arm removed and lens distortion undone (H x W x 3 uint8). A frame
        whose key equals the last one's shows the same scene: its image is reused (removal costs
        tens of ms, and the driver often looks twice at an unchanged scene)."""
        if frame.key is not None and self._last is not None and self._last[0] == frame.key:
            return self._last[1].copy()
        image = self.arm_remover(frame.image, frame.joint_state).image if self.remove_arm else frame.image
        image = undistort(self.calibration.info, image)
        self._last = (frame.key, image.copy()) if frame.key is not None else None
        return image

    def locate(self, image: np.ndarray) -> PuckSighting:
        """Where the puck lies in a robot image."""
        return self.locator.locate(image)

    def puck_visible(self, cell: Cell, joint_state: JointState, arm_joints, arm_q: np.ndarray) -> bool:
        """Does the robot model, posed at ``arm_q``, leave a puck in ``cell`` (nearly) all in view?"""
        return self.visibility.visible_with_arm(cell, joint_state, arm_joints, arm_q)

    def background(self) -> np.ndarray:
        """The empty scene as the robot's images show it (undistorted)."""
        return undistort(self.calibration.info, self.calibration.background)

    def cache_key(self) -> str:
        """The calibrated camera, for caches of what was searched through it (retract points)."""
        return self.visibility.cache_key()
