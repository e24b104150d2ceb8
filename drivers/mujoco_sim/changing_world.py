"""The compiled scene made to show a :class:`~lfp_baxter.drivers.mujoco_sim.changes_over_time.RoomState`.

Real scene changes where MuJoCo has them, set at run time in the model: every light's diffuse
and the headlight's ambient and diffuse (as ``scene_edits.scale_lights`` scales them, from the
values the scene was built with: static edits included), the camera's ``cam_pos`` and
``cam_quat``, the dropped object's alpha. A shadow is a shading of the image instead (a real one
would need the renderer's shadow maps, several times a render's cost, and would not give a
chosen depth with soft edges): each pixel whose ray meets the table top inside the band is
scaled by 1 - D, where the band is on the table as the true camera now sees it.

Nothing here runs while no change is active: a state equal to the one shown is not applied.
"""

from __future__ import annotations

import mujoco
import numpy as np

from lfp_baxter.drivers.mujoco_sim.camera import SimCamera
from lfp_baxter.drivers.mujoco_sim.changes_over_time import Change, RoomState, room_at
from lfp_baxter.drivers.mujoco_sim.scene_edits import DROPPED_OBJECT, rotation
from lfp_baxter.robots.scene import Scene

__all__ = ["SHADOW_SOFT_M", "SHADOW_WIDTH_SHARE", "ChangingWorld"]

SHADOW_WIDTH_SHARE = 1.0 / 3.0  # the shadow's width (where half dark) of the table's width
SHADOW_SOFT_M = 0.06  # its penumbra: from 1 - D to 1 over this much table, each side


class ChangingWorld:
    """The room ``changes`` make in ``scene`` (and its ``camera``'s shading), frame by frame;
    ``room``: the last frame's, ``applied``: the one shown."""

    def __init__(self, scene: Scene, camera: SimCamera, changes: tuple[Change, ...] = ()) -> None:
        model, cam = scene.model, scene.camera
        self.scene, self.camera, self.changes = scene, camera, tuple(changes)
        self.room = self.applied = RoomState()
        self.frames = 0  # frames given so far
        self._first_frame_s: float | None = None  # the simulated time of frame 0
        self._light_diffuse = model.light_diffuse.copy()
        self._head = model.vis.headlight.ambient.copy(), model.vis.headlight.diffuse.copy()
        self._cam_pos, self._cam_quat = model.cam_pos[cam].copy(), model.cam_quat[cam].copy()
        self._cam_rotation = np.empty(9)
        mujoco.mju_quat2Mat(self._cam_rotation, self._cam_quat)
        self._cam_rotation = self._cam_rotation.reshape(3, 3)  # columns: the camera's x, y (up), z (back)
        self._object = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, DROPPED_OBJECT)
        self._table_y: tuple[bytes, np.ndarray] | None = None  # per camera pose: each pixel's table y

    def next_frame(self, now_s: float) -> RoomState | None:
        """Count one frame, taken at simulated time ``now_s``: its room if that must be applied
        (it differs from the one shown), else None."""
        if not self.changes:
            self.frames += 1
            return None
        if self._first_frame_s is None:
            self._first_frame_s = now_s
        self.room = room_at(self.changes, self.frames, now_s - self._first_frame_s)
        self.frames += 1
        return self.room if self.room.drawn != self.applied.drawn else None

    # -- what the robot's side never sees: what the change has done so far ---------------------
    def state(self) -> dict:
        """The changes' names, frames given, the last frame's simulated seconds since frame 0,
        the light factor, how far the camera moved (m) and turned (degrees) from where it was
        built, the shadows on the table, whether the object is down."""
        room = self.room
        moved_m, turned_deg = self.camera_moved()
        return {"changes": [c.name for c in self.changes], "frames": self.frames, "seconds": room.seconds,
                "light_factor": room.light_factor, "camera_moved_m": moved_m, "camera_turned_deg": turned_deg,
                "shadows": [{"depth": d, "progress": p} for d, p in room.shadows], "object_dropped": room.dropped}

    def camera_moved(self) -> tuple[float, float]:
        """How far the camera is from where it was built (metres) and how far it is turned (degrees)."""
        model, cam = self.scene.model, self.scene.camera
        turn = np.empty(9)
        mujoco.mju_quat2Mat(turn, model.cam_quat[cam])
        relative = turn.reshape(3, 3) @ self._cam_rotation.T
        angle = np.degrees(np.arccos(np.clip((np.trace(relative) - 1.0) / 2.0, -1.0, 1.0)))
        return float(np.linalg.norm(model.cam_pos[cam] - self._cam_pos)), float(angle)

    # -- showing a state -----------------------------------------------------------------------
    def apply(self, state: RoomState, data: mujoco.MjData) -> None:
        """Make the model (and ``data``'s camera pose) show ``state``. On the render thread, so
        that no render in flight sees half of it."""
        model, shown = self.scene.model, self.applied
        if state.light_factor != shown.light_factor:
            factor = state.light_factor
            model.light_diffuse[:] = self._light_diffuse * factor
            model.vis.headlight.ambient[:] = self._head[0] * factor
            model.vis.headlight.diffuse[:] = self._head[1] * factor
        if state.knocks != shown.knocks:
            self._knock(state.knocks)
            mujoco.mj_camlight(model, data)
        if state.dropped != shown.dropped:
            if self._object < 0:
                raise RuntimeError(f"the scene has no {DROPPED_OBJECT!r} geom (object-drop's spec edit)")
            model.geom_rgba[self._object, 3] = 1.0 if state.dropped else 0.0
        if state.shadows != shown.shadows or (state.shadows and state.knocks != shown.knocks):
            shade = self._shade(state.shadows, data) if state.shadows else None
            self.camera.set_shade(repr(state.shadows).encode(), shade)
        self.applied = state

    def _knock(self, knocks) -> None:
        """The camera as built, then each knock: moved parallel to its image plane so the grid's
        centre moves that many pixels along the knock's image direction, turned about its axis."""
        model, cam, ws = self.scene.model, self.scene.camera, self.scene.workspace
        grid_centre = np.array([*ws.grid_centre_xy, ws.table_top_z])
        depth = -(self._cam_rotation.T @ (grid_centre - self._cam_pos))[2]
        focal = 0.5 * ws.camera.height / np.tan(np.radians(model.cam_fovy[cam]) / 2.0)
        position, turned = self._cam_pos.copy(), self._cam_rotation.copy()
        for pixels, degrees, axis, (du, dv) in knocks:
            # A point at depth d moves -f dx / d in u and +f dy / d in v when the camera moves (dx, dy).
            position += self._cam_rotation @ (np.array([-du, dv, 0.0]) * pixels * depth / focal)
            turned = rotation(np.asarray(axis, dtype=float), degrees) @ turned
        model.cam_pos[cam] = position
        mujoco.mju_mat2Quat(model.cam_quat[cam], turned.reshape(-1))

    def _shade(self, shadows, data: mujoco.MjData) -> np.ndarray:
        """The image's light factor (H x W): 1 - D in each shadow's band, 1 off the table."""
        ws = self.scene.workspace
        y = self._pixel_table_y(data)
        width = SHADOW_WIDTH_SHARE * ws.table_size_xy[1]
        # The band enters over the table's +y edge (the robot's left, the image's left) and
        # leaves over its -y edge, wholly off the table at either end.
        top = ws.table_centre_xy[1] + ws.table_size_xy[1] / 2.0 + width / 2.0 + SHADOW_SOFT_M
        bottom = ws.table_centre_xy[1] - ws.table_size_xy[1] / 2.0 - width / 2.0 - SHADOW_SOFT_M
        shade = np.ones(y.shape, dtype=np.float32)
        for depth, progress in shadows:
            centre = top + progress * (bottom - top)
            inside = np.clip((width / 2.0 + SHADOW_SOFT_M / 2.0 - np.abs(y - centre)) / SHADOW_SOFT_M, 0.0, 1.0)
            shade *= 1.0 - depth * inside * inside * (3.0 - 2.0 * inside)  # a smooth penumbra
        return shade

    def _pixel_table_y(self, data: mujoco.MjData) -> np.ndarray:
        """Each pixel's base y where its ray meets the table top (infinite: off the table)."""
        cam, ws = self.scene.camera, self.scene.workspace
        position, xmat = data.cam_xpos[cam].copy(), data.cam_xmat[cam].reshape(3, 3).copy()
        key = position.tobytes() + xmat.tobytes()
        if self._table_y is not None and self._table_y[0] == key:
            return self._table_y[1]
        height, width = self.camera.height, self.camera.width
        focal = 0.5 * height / np.tan(np.radians(self.scene.model.cam_fovy[cam]) / 2.0)
        u, v = np.meshgrid(np.arange(width) - (width - 1) / 2.0, np.arange(height) - (height - 1) / 2.0)
        rays = np.stack([u / focal, -v / focal, -np.ones_like(u)], axis=-1) @ xmat.T  # camera looks along -z
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (ws.table_top_z - position[2]) / rays[..., 2]
        x, y = position[0] + t * rays[..., 0], position[1] + t * rays[..., 1]
        half, centre = ws.table_size_xy / 2.0, ws.table_centre_xy
        on_table = (t > 0) & (np.abs(x - centre[0]) <= half[0]) & (np.abs(y - centre[1]) <= half[1])
        table_y = np.where(on_table, y, np.inf).astype(np.float32)
        self._table_y = (key, table_y)
        return table_y
