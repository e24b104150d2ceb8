"""The overhead camera of the simulation: offscreen MuJoCo renders of chosen geom groups."""

from __future__ import annotations

import enum

import mujoco
import numpy as np

from robots.scene import GROUP_HUMAN, GROUP_ROBOT, GROUP_WORLD, Scene


class View(str, enum.Enum):
    """What a render shows. The robot's own images never show the robot (see ``ROBOT``)."""

    ROBOT = "robot"  # table and puck; robot hidden (stand-in for arm removal until calibration lands)
    HUMAN = "human"  # table, puck and the human demonstrator's arm
    FULL = "full"  # everything, robot included


_GROUPS = {
    View.ROBOT: (GROUP_WORLD,),
    View.HUMAN: (GROUP_WORLD, GROUP_HUMAN),
    View.FULL: (GROUP_WORLD, GROUP_ROBOT, GROUP_HUMAN),
}


class SimCamera:
    def __init__(self, scene: Scene) -> None:
        cam = scene.workspace.camera
        self.scene = scene
        self.height, self.width = cam.height, cam.width
        self._renderer = mujoco.Renderer(scene.model, height=cam.height, width=cam.width)
        self._segmenter: mujoco.Renderer | None = None
        self._antialiased: mujoco.Renderer | None = None
        self._options = {}
        for view, groups in _GROUPS.items():
            option = mujoco.MjvOption()
            option.geomgroup[:] = 0
            for group in groups:
                option.geomgroup[group] = 1
            self._options[view] = option

    def render(self, data: mujoco.MjData, view: View = View.ROBOT, antialias: bool = False) -> np.ndarray:
        """An RGB uint8 image (H x W x 3) of the current state.

        ``antialias``: 4x multisampled, as a real lens blurs edges; several times slower on a
        software renderer, so only for images measured to sub-pixel accuracy (calibration).
        """
        renderer = self._antialiased_renderer() if antialias else self._renderer
        renderer.update_scene(data, camera=self.scene.camera, scene_option=self._options[View(view)])
        return renderer.render().copy()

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
        for view in (View.FULL, View.ROBOT):
            option = mujoco.MjvOption()
            option.geomgroup[:] = self._options[view].geomgroup
            option.geomgroup[GROUP_HUMAN] = 0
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
