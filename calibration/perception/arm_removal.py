"""Removing the robot from the overhead image: the paper's "segmentation routine based on a known
camera pose and robot model, coupled with a background image of the environment".

The robot's mask comes from its joint state alone (:mod:`lfp_baxter.calibration.perception.robot_silhouette`), grown
by a small margin for what the model and the calibration miss (a cable, a sub-pixel pose error),
and the masked pixels are replaced by the background: the empty scene, captured when the camera
was calibrated, or the room as it is now (``use_background``). What the arm hides cannot be recovered, so the robot's motions end with the
gripper clear of the puck (see ``drivers/grid_arm/motion/pick_place.py``).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from lfp_baxter.calibration.perception.robot_silhouette import RobotSilhouette

DEFAULT_MARGIN_PX = 2


@dataclass(frozen=True)
class RemovedArm:
    image: np.ndarray  # H x W x 3 uint8: the camera image with the robot replaced by the background
    mask: np.ndarray  # H x W bool: the pixels replaced (the robot's silhouette grown by the margin)


class ArmRemover:
    def __init__(self, silhouette: RobotSilhouette, background: np.ndarray, margin_px: int = DEFAULT_MARGIN_PX) -> None:
        info = silhouette.info
        if background.shape != (info.height, info.width, 3) or background.dtype != np.uint8:
            raise ValueError(f"the background must be a {info.height} x {info.width} x 3 uint8 image like the "
                             f"camera's, got {background.shape} {background.dtype}")
        if int(margin_px) != margin_px or margin_px < 0:
            raise ValueError(f"the mask margin must be a whole number of pixels >= 0, got {margin_px!r}")
        self.silhouette = silhouette
        self.background = background
        self.margin_px = int(margin_px)
        size = 2 * self.margin_px + 1
        self._grow = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (size, size)) if margin_px else None

    def use_background(self, background: np.ndarray) -> None:
        """Fill from ``background`` from now on (the empty scene as it is now,
        ``lfp_baxter.calibration.perception.room_model``)."""
        if background.shape != self.background.shape or background.dtype != np.uint8:
            raise ValueError(f"the background must be a {self.background.shape} uint8 image like the camera's, "
                             f"got {background.shape} {background.dtype}")
        self.background = background

    def mask(self, joint_state) -> np.ndarray:
        """The pixels to replace: the robot's silhouette grown by the margin."""
        mask = self.silhouette.mask(joint_state)
        if self._grow is None:
            return mask
        return cv2.dilate(mask.view(np.uint8), self._grow).view(bool)

    def __call__(self, image: np.ndarray, joint_state, mask: np.ndarray | None = None) -> RemovedArm:
        """``image`` with the robot (posed as ``joint_state`` says) replaced by the background.
        ``mask``: ``self.mask(joint_state)`` if the caller already has it."""
        if image.shape != self.background.shape or image.dtype != np.uint8:
            raise ValueError(f"expected a {self.background.shape} uint8 camera image, got {image.shape} {image.dtype}")
        mask = self.mask(joint_state) if mask is None else mask
        removed = image.copy()
        removed[mask] = self.background[mask]
        return RemovedArm(removed, mask)
