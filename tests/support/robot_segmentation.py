"""What MuJoCo's segmentation render says the robot covers: the truth a silhouette is checked against."""

from contextlib import contextmanager

import mujoco
import numpy as np

from lfp_baxter.robots.scene import GROUP_ROBOT, GROUP_WORLD


def mujoco_robot_mask(sim, segmenter: mujoco.Renderer) -> np.ndarray:
    """The pixels where a robot geom is the nearest surface in ``sim``'s camera (the world drawn
    too, so that the table hides what is below it)."""
    model = sim.scene.model
    option = mujoco.MjvOption()
    option.geomgroup[:] = 0
    option.geomgroup[GROUP_WORLD] = option.geomgroup[GROUP_ROBOT] = 1
    segmenter.update_scene(sim.data, camera=sim.scene.camera, scene_option=option)
    seg = segmenter.render()
    robot_geoms = np.flatnonzero(model.geom_group == GROUP_ROBOT)
    return (seg[:, :, 1] == mujoco.mjtObj.mjOBJ_GEOM) & np.isin(seg[:, :, 0], robot_geoms)


@contextmanager
def segmentation_renderer(sim):
    """A renderer of ``sim``'s camera image size that draws segmentation, closed afterwards."""
    renderer = mujoco.Renderer(sim.scene.model, sim.workspace.camera.height, sim.workspace.camera.width)
    renderer.enable_segmentation_rendering()
    try:
        yield renderer
    finally:
        renderer.close()
