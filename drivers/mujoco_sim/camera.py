"""The overhead camera of the simulation: offscreen MuJoCo renders of chosen geom groups.

``View.CAMERA`` is what a real camera would see: everything, the robot included. The robot's
images are made from it by model-based arm removal (``lfp_baxter.calibration.perception.arm_removal``), as on the real
robot. ``View.WITHOUT_ROBOT`` hides the robot in the renderer: the test oracle for that removal,
and the quick look the planner takes to check that the arm leaves the puck in view.
"""

from __future__ import annotations

import contextlib
import enum
import hashlib
from collections.abc import Callable

import mujoco
import numpy as np

from lfp_baxter.robots.scene import GROUP_HUMAN, GROUP_ROBOT, GROUP_WORLD, Scene, build_scene


class View(str, enum.Enum):
    """What a render shows."""

    CAMERA = "camera"  # everything in view: table, puck, robot, the human when present
    WITHOUT_ROBOT = "without-robot"  # the same with the robot hidden (test oracle)


_GROUPS = {
    View.CAMERA: (GROUP_WORLD, GROUP_ROBOT, GROUP_HUMAN),
    View.WITHOUT_ROBOT: (GROUP_WORLD, GROUP_HUMAN),
}


class SimCamera:
    def __init__(self, scene: Scene, frame_effect: Callable[[np.ndarray], np.ndarray] | None = None) -> None:
        """``frame_effect``: applied to every rendered frame, as a camera's noise or blur would be
        (a perturbed world, ``drivers/mujoco_sim/perturbations.py``); never cached, so noise is fresh."""
        cam = scene.workspace.camera
        self.scene = scene
        self._frame_effect = frame_effect
        self.height, self.width = cam.height, cam.width
        self._renderer = mujoco.Renderer(scene.model, height=cam.height, width=cam.width)
        self._segmenter: mujoco.Renderer | None = None
        self._antialiased: mujoco.Renderer | None = None
        self._robot_geoms = np.flatnonzero(scene.model.geom_group == GROUP_ROBOT)
        self._robot_alpha = scene.model.geom_rgba[self._robot_geoms, 3].copy()
        aspect = cam.width / cam.height
        self._tan_half_fov = np.array([aspect, 1.0]) * np.tan(np.radians(scene.model.cam_fovy[scene.camera]) / 2.0)
        self._last: dict[tuple[View, bool], tuple[bytes, np.ndarray]] = {}  # the last render per kind
        self._shade: tuple[bytes, np.ndarray] | None = None  # a shadow's light factor per pixel (set_shade)
        self._options = {}
        for view, groups in _GROUPS.items():
            option = mujoco.MjvOption()
            option.geomgroup[:] = 0
            for group in groups:
                option.geomgroup[group] = 1
            self._options[view] = option

    def render(self, data: mujoco.MjData, view: View = View.CAMERA, antialias: bool = False) -> np.ndarray:
        """An RGB uint8 image (H x W x 3) of the current state.

        ``antialias``: 4x multisampled, as a real lens blurs edges; several times slower on a
        software renderer, so only for images measured to sub-pixel accuracy (calibration).
        """
        view = View(view)
        # A software renderer takes tens of ms; the scene often has not moved since the last
        # render (the policy looks right after the driver looked to locate the puck). What is
        # drawn is fixed by the geoms' and the camera's poses and the lights: the same, the same image.
        key = self._drawn_key(data)
        last = self._last.get((view, antialias))
        if last is not None and last[0] == key:
            return self._effect(self._shaded(last[1].copy()))
        renderer = self._antialiased_renderer() if antialias else self._renderer
        with self._robot_outside_view_skipped(data):
            renderer.update_scene(data, camera=self.scene.camera, scene_option=self._options[view])
        image = renderer.render().copy()
        self._last[view, antialias] = (key, image)
        return self._effect(self._shaded(image.copy()))

    def _effect(self, image: np.ndarray) -> np.ndarray:
        return image if self._frame_effect is None else self._frame_effect(image)

    def set_shade(self, key: bytes, factor: np.ndarray | None) -> None:
        """Every later image times ``factor`` (H x W: a shadow on the table, ``changing_world``),
        before the frame effect; None: no shade. ``key``: what the shade is, for ``pose_key``."""
        self._shade = None if factor is None else (key, factor[..., None])

    def _shaded(self, image: np.ndarray) -> np.ndarray:
        if self._shade is None:
            return image
        return np.clip(np.rint(image * self._shade[1]), 0, 255).astype(np.uint8)

    def pose_key(self, data: mujoco.MjData) -> bytes:
        """A digest of everything that decides what the camera sees: equal keys, equal images."""
        drawn = self._drawn_key(data)
        return drawn if self._shade is None else hashlib.blake2b(drawn + self._shade[0], digest_size=16).digest()

    def _drawn_key(self, data: mujoco.MjData) -> bytes:
        """What the renderer draws: the geoms' and the camera's poses, the colours, the lights."""
        model = self.scene.model
        digest = hashlib.blake2b(digest_size=16)
        for array in (data.geom_xpos, data.geom_xmat, data.cam_xpos, data.cam_xmat, model.geom_rgba,
                      model.light_diffuse, model.vis.headlight.ambient, model.vis.headlight.diffuse):
            digest.update(np.ascontiguousarray(array).tobytes())
        return digest.digest()

    @contextlib.contextmanager
    def _robot_outside_view_skipped(self, data: mujoco.MjData):
        """Leave out robot geoms wholly outside the camera's view (MuJoCo skips alpha-0 geoms).

        Frustum culling, as a GPU engine does: the pedestal, torso and tucked arm never reach
        the image, yet drawing them costs a software renderer much of a render's time.
        """
        model = self.scene.model
        centre = data.geom_xpos[self._robot_geoms] - data.cam_xpos[self.scene.camera]
        local = centre @ data.cam_xmat[self.scene.camera].reshape(3, 3)  # camera frame: looks along -z
        depth = -local[:, 2]
        radius = model.geom_rbound[self._robot_geoms]
        slack = radius[:, None] * np.sqrt(1.0 + self._tan_half_fov**2)  # a sphere touching a side plane
        inside = (depth + radius > 0) & np.all(np.abs(local[:, :2]) <= depth[:, None] * self._tan_half_fov + slack, axis=1)
        model.geom_rgba[self._robot_geoms[~inside], 3] = 0.0
        try:
            yield
        finally:
            model.geom_rgba[self._robot_geoms, 3] = self._robot_alpha

    def _antialiased_renderer(self) -> mujoco.Renderer:
        if self._antialiased is None:
            # The sample count is read when a render context is made: make this one with 4.
            quality = self.scene.model.vis.quality
            saved, quality.offsamples = quality.offsamples, 4
            try:
                self._antialiased = mujoco.Renderer(self.scene.model, height=self.height, width=self.width)
            finally:
                quality.offsamples = saved
        return self._antialiased

    def visible_fraction(self, data: mujoco.MjData, body: int) -> float:
        """Share of ``body``'s pixels that the robot does not hide (quarter resolution)."""
        if self._segmenter is None:
            self._segmenter = mujoco.Renderer(self.scene.model, self.height // 2, self.width // 2)
            self._segmenter.enable_segmentation_rendering()
        model = self.scene.model
        body_geoms = np.flatnonzero(model.geom_bodyid == body)
        counts = []
        for view in (View.CAMERA, View.WITHOUT_ROBOT):
            option = mujoco.MjvOption()
            option.geomgroup[:] = self._options[view].geomgroup
            option.geomgroup[GROUP_HUMAN] = 0
            with self._robot_outside_view_skipped(data):
                self._segmenter.update_scene(data, camera=self.scene.camera, scene_option=option)
            seg = self._segmenter.render()
            is_geom = seg[:, :, 1] == mujoco.mjtObj.mjOBJ_GEOM
            counts.append(np.count_nonzero(is_geom & np.isin(seg[:, :, 0], body_geoms)))
        seen, unoccluded = counts
        return seen / unoccluded if unoccluded else 0.0

    def close(self) -> None:
        self._renderer.close()
        for renderer in (self._segmenter, self._antialiased):
            if renderer is not None:
                renderer.close()


def render_empty_table(workspace, edit=None, robot=None) -> np.ndarray:
    """The camera's antialiased image of ``workspace``'s scene (``edit``: a scene edit, as
    ``lfp_baxter.robots.scene.build_scene`` takes) with the robot hidden and the puck and the human out of
    view: the empty grid as calibration sees it, for benches and tests of calibration. ``robot``:
    the robot of the catalogue in the scene (default: Baxter)."""
    scene = build_scene(workspace, edit=edit, robot=robot)
    data = mujoco.MjData(scene.model)
    data.qpos[scene.puck_qpos_adr: scene.puck_qpos_adr + 3] = [0.0, 3.0, -0.5]  # on the floor, out of view
    for mocap in scene.human_mocap.values():
        data.mocap_pos[mocap] = [2.0, 0.0, -0.5]
    mujoco.mj_forward(scene.model, data)
    camera = SimCamera(scene)
    try:
        return camera.render(data, View.WITHOUT_ROBOT, antialias=True)
    finally:
        camera.close()
