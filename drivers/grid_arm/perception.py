"""What the robot makes of its camera: the robot's image and where the puck lies in it.

One frame's way from the camera to the learning side: the camera's frame (the robot in view)
has the arm removed by the robot model posed at the frame's joint state and the calibrated
camera, the removed pixels filled from the empty scene as it is now
(``lfp_baxter.calibration.perception.arm_removal``); then lens distortion is undone.

The camera's pose is checked in every frame against the grid (``CameraPoseWatch``) and followed
when it moves: arm removal then uses the current pose (the arm is drawn for it, the background
carried into its view), and each robot image is registered back into the calibrated camera's
view by the table plane's homography, so that everything made in the calibrated geometry (the
learning side's grid view, the locator, the scene change) stays valid. The check of each view is
``last_check``.

The room's light is followed too (``lfp_baxter.calibration.perception.room_model``): the empty
scene of the calibrated view (the calibration's background, undistorted) is kept current from
every new robot image, the arm's pixels and the puck's place left out, and the locator, the scene
change, ``background()`` and arm removal (its background relit by the same light field) use the
room as it is now. The puck is located in the robot image
(``lfp_baxter.calibration.perception.puck_locator``), and the planner asks here whether a pose of the arm would leave
the puck in view (``lfp_baxter.calibration.perception.puck_visibility``); both know the puck measured once at
start-up (``measure_puck``, ``lfp_baxter.calibration.perception.puck_size``). Every backend shares
this, so a real robot's images are made exactly as the simulation's.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import cv2
import numpy as np

from lfp_baxter.calibration.perception.arm_removal import DEFAULT_MARGIN_PX, ArmRemover
from lfp_baxter.calibration.camera.camera_calibration import CameraCalibration
from lfp_baxter.calibration.camera.camera_info import CameraInfo
from lfp_baxter.calibration.camera.camera_pose import project
from lfp_baxter.calibration.camera.pose_watch import CameraPoseWatch
from lfp_baxter.calibration.camera.table_plane_change import ViewRegistration, table_plane_change
from lfp_baxter.calibration.perception.puck_locator import PuckLocator, PuckSighting
from lfp_baxter.calibration.perception.puck_size import SURVEY_SIGHTINGS, PuckSize, PuckSizeError, measured_puck, nominal_puck
from lfp_baxter.calibration.perception.puck_visibility import PuckVisibility
from lfp_baxter.calibration.perception.robot_silhouette import RobotSilhouette
from lfp_baxter.calibration.perception.room_model import RoomModel, RoomUpdate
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
                 margin_px: int = DEFAULT_MARGIN_PX, robot=None) -> None:
        """``robot``: the ``RobotDescription`` whose silhouette is removed (default: Baxter)."""
        self.calibration, self.workspace = calibration, workspace
        self.remove_arm = bool(remove_arm)
        silhouette = RobotSilhouette(calibration.info, calibration.pose, workspace.table_top_corners(), robot)
        self.arm_remover = ArmRemover(silhouette, calibration.background, margin_px)
        self.locator = PuckLocator(calibration, workspace)
        self.visibility = PuckVisibility(self.arm_remover, calibration, workspace)
        self.camera_watch = CameraPoseWatch(calibration, workspace)
        self.camera = calibration  # the camera as it is now: the calibration's, or with the pose it moved to
        self.last_check: ViewCheck | None = None  # what the last robot image's view checked of the camera
        self._registration: ViewRegistration | None = None  # once the camera has moved
        self._last: tuple[object, np.ndarray] | None = None  # (frame key, robot image)
        self._last_mask: tuple | None = None  # (joint names, positions, mask)
        self._scene_change: SceneChange | None = None
        # The room as it is now, in the calibrated view (where the robot images are)
        self._ideal = CameraInfo(width=calibration.info.width, height=calibration.info.height, K=calibration.info.K,
                                 camera_name=calibration.info.camera_name)
        self.room = RoomModel(undistort(calibration.info, calibration.background), self._table_in_view(),
                              least_lasting_px=LASTING_PUCKS * self.locator.puck_px)
        self._room_update = RoomUpdate(self.room.light)  # what the last new frame told of the room
        self._located_version = self._changes_version = self._removal_version = 0  # the room's, each uses
        self._puck_places: tuple[tuple[float, float, float], ...] = ()  # (u, v, radius px) kept out of the room
        self._puck_top_z = workspace.table_top_z + workspace.puck_height
        self._keep_around(self.locator.puck_px)

    def robot_image(self, frame: CameraFrame, mask: np.ndarray | None = None, puck_cell: Cell | None = None) -> np.ndarray:
        """The frame with the arm removed and lens distortion undone (H x W x 3 uint8), in the
        calibrated camera's view. A frame whose key equals the last one's shows the same scene:
        its image is reused (removal is the costly step, and the driver often looks twice at an
        unchanged scene). ``mask``: the robot's mask at the frame's joint state (``arm_mask``), if
        the caller made it already. ``puck_cell``: where the puck is believed to be (left out of
        the camera's check). Raises ``RoomChangedError`` when the camera moved past following."""
        if self.is_cached(frame):  # the same scene: nothing more corrected since
            self.last_check = dataclasses.replace(self.last_check, corrections=()) if self.last_check else None
            return self._last[1].copy()
        if self.remove_arm:
            mask = self.arm_mask(frame.joint_state) if mask is None else mask
        check = self.camera_watch.check(frame.image, mask, puck_cell)
        if check.correction is not None:
            self._follow_camera()
            mask = self.arm_mask(frame.joint_state) if self.remove_arm else None
        image = self._robot_view(frame, mask)
        self._room_update = update = self.room.update(image, mask, self._puck_places + self._believed_place(puck_cell),
                                                      frame.stamp)
        if update.changed and self.remove_arm:  # the arm's pixels filled from the room as it is now
            image = self._robot_view(frame, mask)
        camera = () if check.correction is None else (check.correction,)
        self.last_check = ViewCheck(camera_residual_px=check.residual.residual_px, light=update.light,
                                    corrections=camera + update.corrections)
        self._last = (frame.key, image.copy()) if frame.key is not None else None
        return image

    def _robot_view(self, frame: CameraFrame, mask: np.ndarray | None) -> np.ndarray:
        """The frame, the arm removed (filled from the room as it is now), lens undone, in the calibrated view."""
        if self.remove_arm and self._removal_version != self.room.version:
            self.arm_remover.use_background(self.room.relit(self.camera.background))
            self._removal_version = self.room.version
        image = self.arm_remover(frame.image, frame.joint_state, mask).image if self.remove_arm else frame.image
        image = undistort(self.calibration.info, image)
        if self._registration is not None:
            image = self._registration(image)
        return image

    def _follow_camera(self) -> None:
        """Take the pose the watch holds now: arm removal and what projects into the camera's
        frames (puck visibility) drawn for it, the robot's images registered back into the calibrated view."""
        watch, cal = self.camera_watch, self.calibration
        self.camera = dataclasses.replace(cal, pose=watch.pose, background=watch.background)
        remover = self.arm_remover
        self.arm_remover = ArmRemover(remover.silhouette.with_pose(watch.pose), watch.background, remover.margin_px)
        self._removal_version = -1  # its background relit by the room's light at its next use
        self.visibility = PuckVisibility(self.arm_remover, self.camera, self.workspace, self.visibility.min_fraction)
        change = table_plane_change(cal.info, watch.pose, cal.pose, self.workspace.table_top_z)
        self._registration = ViewRegistration(change, undistort(cal.info, watch.background), self.room.calibration_background)
        self._last_mask = None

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

    def _believed_place(self, cell: Cell | None) -> tuple[tuple[float, float, float], ...]:
        """Where the puck is believed to be (a cell just reset to, not yet located), kept out of
        the room's lasting changes as its sightings are."""
        if cell is None:
            return ()
        x, y = self.workspace.cell_centre_xy(cell)
        (u, v), = project(self._ideal, self.calibration.pose, [(x, y, self._puck_top_z)])
        return ((float(u), float(v), self._puck_keep_px),)

    def _keep_around(self, puck_px: float) -> None:
        """Keep the room's lasting changes out of twice a puck's size (``puck_px``: its area) around it."""
        self._puck_keep_px = 2.0 * np.sqrt(puck_px / np.pi)

    def _current_locator(self) -> PuckLocator:
        """The locator, comparing with the empty scene as it is now."""
        if self._located_version != self.room.version:
            self.locator.use_background(self.background())
            self._located_version = self.room.version
        return self.locator

    def locate(self, image: np.ndarray) -> PuckSighting:
        """Where the puck lies in a robot image, against the empty scene as it is now."""
        sighting = self._current_locator().locate(image)
        places = [sighting.position_xy] if sighting.found else list(sighting.candidates)
        if places:  # the puck stays put for long: its place is never taken into the room's background
            uv = project(self._ideal, self.calibration.pose, [(x, y, self._puck_top_z) for x, y in places])
            self._puck_places = tuple((float(u), float(v), self._puck_keep_px) for u, v in uv)
        return sighting

    def measure_puck(self, look: Callable[[], np.ndarray], clear_view: Callable[[], None] | None = None) -> PuckSize:
        """Measure the puck in ``SURVEY_SIGHTINGS`` robot images ``look()`` gives (one whole puck
        alone in view), and gate and model it so from now on. When they show no whole puck (the
        arm may hide part of it), ``clear_view()`` and look again. Still none: the workspace
        file's puck where the usual gate sees a puck (its size not to be trusted), or where more
        of the view has changed than a puck explains (the room changed since calibration, a
        hand: the room's watch judges that); its source says why. Else raises
        ``puck_size.PuckSizeError`` (what was seen), changing nothing. Once, at start-up."""
        images: list[np.ndarray] = []

        def measured() -> PuckSize:
            images[:] = [look() for _ in range(SURVEY_SIGHTINGS)]
            return measured_puck([self._current_locator().survey(image) for image in images],
                                 self.locator.nominal_radius * 2.0)
        try:
            size = measured()
        except PuckSizeError:
            if clear_view is None:
                raise
            clear_view()
            try:
                size = measured()
            except PuckSizeError as error:
                if not (self._current_locator().locate(images[-1]).found or self.scene_change.hand_in_view(images[-1])):
                    raise
                size = nominal_puck(self.locator.nominal_radius * 2.0, str(error))
        self.locator.use_puck_size(size)
        self.visibility.use_puck_size(size)
        self._keep_around(max(self.locator.puck_px, self.locator.nominal_puck_px))
        self._scene_change = None  # its hand threshold counts pucks' areas
        return size

    @property
    def puck_size(self) -> PuckSize:
        """The puck the robot knows (the workspace file's until ``measure_puck``)."""
        return self.locator.puck_size

    def puck_visible(self, cell: Cell, joint_state: JointState, arm_joints, arm_q: np.ndarray) -> bool:
        """Does the robot model, posed at ``arm_q``, leave a puck in ``cell`` (nearly) all in view?"""
        return self.visibility.visible_with_arm(cell, joint_state, arm_joints, arm_q)

    @property
    def scene_change(self) -> SceneChange:
        """Differences of the robot's images from the empty scene and from each other (a hand in
        view: more changed than ``HAND_PUCKS`` pucks' areas); made at its first use."""
        if self._scene_change is None:
            # the larger of the measured and the file's puck: a big puck alone is no hand, and a
            # small one makes the watch no more jumpy than the file's
            puck_px = max(self.locator.puck_px, self.locator.nominal_puck_px)
            self._scene_change = SceneChange(self.background(), HAND_PUCKS * puck_px)
            self._changes_version = self.room.version
        elif self._changes_version != self.room.version:
            self._scene_change.use_background(self.background())
            self._changes_version = self.room.version
        return self._scene_change

    def background(self) -> np.ndarray:
        """The empty scene as the robot's images show it now (undistorted, read-only): the
        calibration's until the room's light changes; the same array until it changes again."""
        return self.room.background

    def _table_in_view(self) -> np.ndarray:
        """The table top's pixels (H x W bool) in the robot's images (the calibrated view, lens undone)."""
        info = self._ideal
        table = np.zeros((info.height, info.width), np.uint8)
        outline = project(info, self.calibration.pose, self.workspace.table_top_corners())
        cv2.fillPoly(table, [np.round(outline).astype(np.int32)], 1)
        return table > 0

    def cache_key(self) -> str:
        """The calibrated camera, for caches of what was searched through it (retract points)."""
        return self.visibility.cache_key()
