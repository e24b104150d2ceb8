"""What the robot makes of its camera: the robot's image and where the puck lies in it.

One frame's way from the camera to the learning side: the camera's frame (the robot in view)
has the arm removed by the robot model posed at the frame's joint state and the calibrated
camera, the removed pixels filled from the empty scene as it is now; then lens distortion is
undone. The empty scene is the calibration's background kept current as the room's light changes
(``lfp_baxter.calibration.perception.room_model``, updated from every new frame, the arm's pixels
left out); arm removal, the locator and the scene-change test all use the room as it is now. The puck is located in that image
(``lfp_baxter.calibration.perception.puck_locator``), and the planner asks here whether a pose of the arm would leave
the puck in view (``lfp_baxter.calibration.perception.puck_visibility``). Every backend shares this, so a real robot's
images are made exactly as the simulation's.
"""

from __future__ import annotations

import cv2
import numpy as np

from lfp_baxter.calibration.perception.arm_removal import DEFAULT_MARGIN_PX, ArmRemover
from lfp_baxter.calibration.camera.camera_calibration import CameraCalibration
from lfp_baxter.calibration.camera.camera_pose import project
from lfp_baxter.calibration.perception.room_model import RoomModel, RoomUpdate
from lfp_baxter.calibration.perception.puck_locator import PuckLocator, PuckSighting
from lfp_baxter.calibration.perception.puck_visibility import PuckVisibility
from lfp_baxter.calibration.perception.robot_silhouette import RobotSilhouette
from lfp_baxter.calibration.perception.scene_change import HAND_PUCKS, SceneChange
from lfp_baxter.calibration.camera.table_view import undistort
from lfp_baxter.core.grid import Cell
from lfp_baxter.core.types import JointState, ViewCheck
from lfp_baxter.drivers.hardware import CameraFrame

__all__ = ["LASTING_PUCKS", "Perception"]

LASTING_PUCKS = 3.0  # a lasting change of the table smaller than this many pucks is never taken in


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
        self._last_mask: tuple | None = None  # (joint names, positions, mask)
        self._scene_change: SceneChange | None = None
        self.room = RoomModel(calibration.background, table_in_frames(calibration, workspace),
                              least_lasting_px=LASTING_PUCKS * self.locator.puck_px)
        self._room_update = RoomUpdate(self.room.light)  # what the last new frame told of the room
        self._located_version = self._changes_version = 0  # the room's version the locator, scene change use
        self._undistorted: tuple[int, np.ndarray] | None = None  # (room version, background())
        self._puck_places: tuple[tuple[float, float, float], ...] = ()  # where the room keeps its changes out
        # around a puck seen: twice its size (u, v, radius in the camera's frames)
        self._puck_radius_px = 2.0 * np.sqrt(self.locator.puck_px / np.pi)

    def robot_image(self, frame: CameraFrame, mask: np.ndarray | None = None) -> np.ndarray:
        """The frame with the arm removed and lens distortion undone (H x W x 3 uint8). A frame
        whose key equals the last one's shows the same scene: its image is reused (removal is the
        costly step, and the driver often looks twice at an unchanged scene). ``mask``: the
        robot's mask at the frame's joint state (``arm_mask``), if the caller made it already."""
        if self.is_cached(frame):  # the same scene: nothing more corrected since
            self._room_update = RoomUpdate(self._room_update.light)
            return self._last[1].copy()
        if self.remove_arm:
            mask = self.arm_mask(frame.joint_state) if mask is None else mask
            image = self.arm_remover(frame.image, frame.joint_state, mask).image
        else:
            image = frame.image
        self._room_update = self.room.update(image, mask, self._puck_places, frame.stamp)
        if self._room_update.changed and self.remove_arm:  # the arm's pixels filled from the room as it is now
            self.arm_remover.use_background(self.room.background)
            image = self.arm_remover(frame.image, frame.joint_state, mask).image
        image = undistort(self.calibration.info, image)
        self._last = (frame.key, image.copy()) if frame.key is not None else None
        return image

    def is_cached(self, frame: CameraFrame) -> bool:
        """Is ``frame``'s robot image the one made last (the same scene)?"""
        return frame.key is not None and self._last is not None and self._last[0] == frame.key

    def arm_mask(self, joint_state: JointState) -> np.ndarray | None:
        """The pixels arm removal replaces for the robot posed at ``joint_state`` (None: nothing
        is removed); the last one again for the same joint positions."""
        if not self.remove_arm:
            return None
        last = self._last_mask
        if last is not None and last[0] == joint_state.names and np.array_equal(last[1], joint_state.position):
            return last[2]
        mask = self.arm_remover.mask(joint_state)
        self._last_mask = (joint_state.names, joint_state.position.copy(), mask)
        return mask

    def view_check(self) -> ViewCheck:
        """What the last new frame told of the room: its light, and the corrections made."""
        return ViewCheck(light=self._room_update.light, corrections=self._room_update.corrections)

    def locate(self, image: np.ndarray) -> PuckSighting:
        """Where the puck lies in a robot image, against the empty scene as it is now."""
        if self._located_version != self.room.version:
            self.locator.use_background(self.background())
            self._located_version = self.room.version
        sighting = self.locator.locate(image)
        places = [sighting.position_xy] if sighting.found else list(sighting.candidates)
        if places:  # the puck stays put for long: its place is never taken into the room's background
            top = self.locator.top_z
            uv = project(self.calibration.info, self.calibration.pose, [(x, y, top) for x, y in places])
            self._puck_places = tuple((float(u), float(v), self._puck_radius_px) for u, v in uv)
        return sighting

    def puck_visible(self, cell: Cell, joint_state: JointState, arm_joints, arm_q: np.ndarray) -> bool:
        """Does the robot model, posed at ``arm_q``, leave a puck in ``cell`` (nearly) all in view?"""
        return self.visibility.visible_with_arm(cell, joint_state, arm_joints, arm_q)

    @property
    def scene_change(self) -> SceneChange:
        """Differences of the robot's images from the empty scene and from each other (a hand in
        view: more changed than ``HAND_PUCKS`` pucks' areas); made at its first use."""
        if self._scene_change is None:
            self._scene_change = SceneChange(self.background(), HAND_PUCKS * self.locator.puck_px)
            self._changes_version = self.room.version
        elif self._changes_version != self.room.version:
            self._scene_change.use_background(self.background())
            self._changes_version = self.room.version
        return self._scene_change

    def background(self) -> np.ndarray:
        """The empty scene as the robot's images show it now (undistorted, read-only): the
        calibration's until the room's light changes; the same array until it changes again."""
        if self._undistorted is None or self._undistorted[0] != self.room.version:
            image = undistort(self.calibration.info, self.room.background)
            image.flags.writeable = False
            self._undistorted = (self.room.version, image)
        return self._undistorted[1]

    def cache_key(self) -> str:
        """The calibrated camera, for caches of what was searched through it (retract points)."""
        return self.visibility.cache_key()


def table_in_frames(calibration: CameraCalibration, workspace) -> np.ndarray:
    """The table top's pixels (H x W bool) in the camera's own frames (lens distortion and all)."""
    info = calibration.info
    table = np.zeros((info.height, info.width), np.uint8)
    outline = project(info, calibration.pose, workspace.table_top_corners())
    cv2.fillPoly(table, [np.round(outline).astype(np.int32)], 1)
    return table > 0
