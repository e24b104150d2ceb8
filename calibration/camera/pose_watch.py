"""The camera's pose watched in every view: checked against the grid, re-estimated when it moved.

Each view's frame is checked against the pose the robot holds (``grid_residual``: where the
grid's painted lines lie from where the pose puts them). Past ``RESIDUAL_LIMIT_PX``, or with the
paint missing from most of the lines where nothing hides them, the pose is estimated again from
that frame (``pose_estimation.calibrate_pose`` with the arm, the puck's cell and whatever else the
arm painted over) and taken when the grid's lines lie on it; each such correction is
said as plain data (``CameraPoseWatch.check``'s ``correction``), with the move's size against the
calibration and against the pose before.

A move past ``MAX_MOVE_M`` or ``MAX_TURN_DEG`` since calibration, or a grid that cannot be found
in ``LOST_AFTER_VIEWS`` views in a row while the check says it moved (and the arm hides none of
it: then a later view is waited for), is past following: a
``RoomChangedError`` naming it, and the same error for every check after, until the robot is
calibrated again (a new watch).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from lfp_baxter.calibration.camera.camera_calibration import CameraCalibration
from lfp_baxter.calibration.camera.camera_pose import CameraPose
from lfp_baxter.calibration.camera.grid_detection import GridNotFoundError
from lfp_baxter.calibration.camera.grid_residual import GridLineSampler, GridResidual
from lfp_baxter.calibration.camera.pose_estimation import calibrate_pose
from lfp_baxter.calibration.camera.table_plane_change import carry_frame
from lfp_baxter.calibration.camera.table_view import grid_corners_px
from lfp_baxter.core.errors import RoomChangedError
from lfp_baxter.core.grid import Cell

__all__ = ["LOST_AFTER_VIEWS", "MAX_MOVE_M", "MAX_TURN_DEG", "RESIDUAL_LIMIT_PX", "CameraPoseWatch", "PoseCheck", "pose_change"]

RESIDUAL_LIMIT_PX = 1.0  # above the unmoved camera's residual (arm moving, noise), below a 1 mm move's
MIN_FOUND_SHARE = 0.5  # of the unhidden samples, those where paint is found: fewer, the lines moved away
MAX_PAINT_BEYOND_SHARE = 0.15  # of the samples one cell past the grid's outer lines (one side: a quarter of them)
# Past this since calibration the table's view has changed too much to follow (at the reference
# 4 cm cell: times the table's Workspace.scale).
MAX_MOVE_M = 0.015
MAX_TURN_DEG = 3.0
LOST_AFTER_VIEWS = 3  # views in a row with the grid moved and not found: not a passing hand
IGNORE_GROWTH_PX = 8  # the masks the caller gives are drawn for the pose before: the move's room


@dataclass(frozen=True)
class PoseCheck:
    """One view's check: the residual against the pose held after it, and the correction made (None: none)."""

    residual: GridResidual
    correction: dict | None = None


def pose_change(before: CameraPose, after: CameraPose) -> tuple[float, float]:
    """(metres, degrees): how far the camera's optical centre moved and how far it turned."""
    turn = after.rotation_base_from_optical @ before.rotation_base_from_optical.T
    angle = np.degrees(np.arccos(np.clip((np.trace(turn) - 1.0) / 2.0, -1.0, 1.0)))
    return float(np.linalg.norm(after.position - before.position)), float(angle)


class CameraPoseWatch:
    """The camera's pose as the robot holds it now (``pose``), starting from ``calibration``'s."""

    def __init__(self, calibration: CameraCalibration, workspace) -> None:
        self.calibration, self.workspace = calibration, workspace
        self.lost: str | None = None  # why the robot cannot follow the camera any more
        self._grow = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * IGNORE_GROWTH_PX + 1,) * 2)
        self._hold(calibration.pose, calibration.background,
                   GridLineSampler(calibration.info, calibration.pose, workspace, calibration.background))

    def _hold(self, pose: CameraPose, background: np.ndarray, sampler: GridLineSampler) -> None:
        info = self.calibration.info
        self.pose = pose
        self.background = background  # the empty scene as the held pose sees it
        self.sampler = sampler
        self._unfound_views = 0
        # the grid's area, and the move's room around it: where a hidden line can fail the detection
        outline = grid_corners_px(info, pose, self.workspace)
        area = np.zeros((info.height, info.width), np.uint8)
        cv2.fillConvexPoly(area, np.rint(outline).astype(np.int32), 1)
        self._grid_area = cv2.dilate(area, self._grow, iterations=2).view(bool)

    @property
    def moved(self) -> bool:
        return self.pose is not self.calibration.pose

    def check(self, image: np.ndarray, arm: np.ndarray | None = None, puck_cell: Cell | None = None) -> PoseCheck:
        """Check the camera's frame ``image`` against the held pose, re-estimating the pose when
        it is off. ``arm`` (H x W bool, drawn for the held pose): the pixels the arm covers, left
        out of the check and painted over for the grid's detection; ``puck_cell``: where the puck
        is believed to be, left out of the check (the dark puck adds no line to the detection).
        Raises ``RoomChangedError`` when the camera is past following (and from then on)."""
        if self.lost is not None:
            raise RoomChangedError(self.lost)
        residual = self._measure(self.sampler, image, arm, puck_cell)
        if not self._off(residual):
            self._unfound_views = 0
            return PoseCheck(residual)
        ignore = None if arm is None else cv2.dilate(arm.view(np.uint8), self._grow).view(bool)
        try:
            estimate = calibrate_pose(image, self.calibration.info, self.workspace, ignore=ignore).pose
        except GridNotFoundError as error:
            if ignore is not None and (ignore & self._grid_area).any():
                return PoseCheck(residual)  # the arm hides part of the grid: a later view will show it
            return self._unfound(residual, str(error))
        background = carry_frame(self.calibration.info, self.calibration.background, self.calibration.pose,
                                 estimate, self.workspace.table_top_z)
        sampler = GridLineSampler(self.calibration.info, estimate, self.workspace, background)
        after = self._measure(sampler, image, arm, puck_cell)
        if after.residual_px is None or after.residual_px > RESIDUAL_LIMIT_PX:
            return self._unfound(residual, "the grid found does not lie on its lines")
        moved_m, turned_deg = pose_change(self.calibration.pose, estimate)
        max_move_m = MAX_MOVE_M * self.workspace.scale
        if moved_m > max_move_m or turned_deg > MAX_TURN_DEG:
            return self._lose(f"the camera moved {moved_m * 100:.1f} cm and {turned_deg:.1f} degrees since "
                              f"calibration (at most {max_move_m * 100:.1f} cm and {MAX_TURN_DEG:.1f} degrees "
                              "can be followed): recalibrate")
        step_m, step_deg = pose_change(self.pose, estimate)
        correction = {"kind": "camera-pose", "residual_before_px": residual.residual_px,
                      "residual_after_px": after.residual_px,
                      "moved_cm": moved_m * 100, "turned_deg": turned_deg,  # against the calibration
                      "step_cm": step_m * 100, "step_deg": step_deg,  # against the pose before
                      "position_m": estimate.position.tolist()}
        self._hold(estimate, background, sampler)
        return PoseCheck(after, correction)

    @staticmethod
    def _measure(sampler: GridLineSampler, image, arm, puck_cell) -> GridResidual:
        return sampler.measure(image, arm, None if puck_cell is None else sampler.near_cell(puck_cell))

    def _off(self, residual: GridResidual) -> bool:
        if residual.residual_px is not None and residual.residual_px > RESIDUAL_LIMIT_PX:
            return True
        if residual.paint_beyond_share > MAX_PAINT_BEYOND_SHARE:
            return True  # moved by about a cell: every line lies on the next one's place
        # the lines not where the pose puts them at all (a move past the profiles' reach)
        return residual.unhidden >= self.sampler.samples // 4 and residual.found_share < MIN_FOUND_SHARE

    def _unfound(self, residual: GridResidual, why: str) -> PoseCheck:
        self._unfound_views += 1
        if self._unfound_views >= LOST_AFTER_VIEWS:
            off = ("not found" if residual.residual_px is None
                   else f"{residual.residual_px:.1f} px") + " from where the camera's pose puts them"
            return self._lose(f"the camera's view of the grid is lost: its lines are {off} and the grid cannot be found ({why}) "
                              f"in {self._unfound_views} views in a row: clear the table's view or recalibrate")
        return PoseCheck(residual)

    def _lose(self, why: str):
        self.lost = why
        raise RoomChangedError(why)
