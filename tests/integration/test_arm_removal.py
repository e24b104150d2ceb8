"""Arm removal in the loop: the sim's robot images against the same scene rendered without the
robot (the oracle), with the arm where the driver's motions leave it and in random poses."""

import numpy as np
import pytest

from lfp_baxter.calibration.perception.arm_removal import ArmRemover
from lfp_baxter.drivers.mujoco_sim import MujocoSimDriver
from lfp_baxter.core.grid import Cell
from lfp_baxter.lfp.observation.grid_view import GridView, darkest_cell
from lfp_baxter.robots.description import load_robot

# Cells whose retract pose leaves the arm over the grid (for some, e.g. (0, 0), it waits beside it).
CELLS = [Cell(4, 0), Cell(8, 0), Cell(4, 2), Cell(10, 2), Cell(0, 4), Cell(6, 4), Cell(2, 6), Cell(6, 6), Cell(4, 8),
         Cell(12, 8)]


@pytest.fixture(scope="module")
def sim():
    with MujocoSimDriver() as driver:  # the default: real arm motion, arm removal
        yield driver


def _grid_box(sim):
    corners = np.array(sim.describe()["camera"]["grid_corners_px"])
    (u0, v0), (u1, v1) = np.floor(corners.min(axis=0)).astype(int), np.ceil(corners.max(axis=0)).astype(int)
    return slice(v0, v1 + 1), slice(u0, u1 + 1)


@pytest.mark.parametrize("cell", CELLS, ids=str)
def test_after_an_action_the_image_is_the_scene_without_the_robot(sim, cell):
    sim.reset_puck(cell)  # the arm where a motion ending in this cell leaves it
    observation = sim.observe()
    oracle = sim.render("without-robot")
    rows, cols = _grid_box(sim)
    arm = np.any(observation.raw_image != oracle, axis=2)[rows, cols]
    difference = np.abs(observation.image.astype(int) - oracle)[rows, cols]
    assert arm.sum() > 1000  # the arm is over the grid in the camera's frame
    assert difference.mean() < 0.05  # measured: 0.0005 on average over all 135 cells, 0.025 at worst
    view = GridView.from_camera(sim.describe()["camera"], 36, 60)
    assert np.abs(view(observation.image) - view(oracle)).mean() < 1e-3
    assert darkest_cell(view(observation.image)) == darkest_cell(view(oracle)) == cell
    puck = oracle[:, :, 0] < 40  # the black puck is the only dark thing on the table
    assert puck.sum() > 400
    assert np.all(observation.raw_image[puck] == oracle[puck], axis=1).mean() > 0.95  # the arm leaves it in view


def test_random_arm_poses_are_removed_over_the_grid(sim):
    rng = np.random.default_rng(1)
    rows, cols = _grid_box(sim)
    untucked = np.array(load_robot().ik_posture)
    sim.reset_puck(Cell(7, 4))
    seen = 0
    try:
        while seen < 10:
            sim.set_arm(np.clip(untucked + rng.uniform(-0.7, 0.7, 7), sim.limits.lower, sim.limits.upper))
            observation, oracle = sim.observe(), sim.render("without-robot")
            arm = np.any(observation.raw_image != oracle, axis=2)[rows, cols]
            if arm.sum() < 3000:
                continue
            seen += 1
            left = np.any(observation.image != oracle, axis=2)
            puck = oracle[:, :, 0] < 40
            # Where the arm covers the puck nothing can bring it back; everything else comes back.
            assert (left & ~puck)[rows, cols].sum() < 0.01 * arm.sum(), (left.sum(), arm.sum())
    finally:
        sim.reset_puck(Cell(7, 4))


def test_the_background_is_the_empty_scene(sim):
    scene = sim.capture_empty_scene()
    sim.reset_puck(Cell(7, 4))
    view = GridView.from_camera(sim.describe()["camera"], 36, 60)
    empty = view(scene.background)
    assert empty.min() > 0.2  # no puck (RGB about 5) anywhere on the grid
    assert np.abs(empty - view(sim.render("without-robot"))).max() > 0.3  # ... where there is one now
    assert sim.true_puck_cell()[0] == Cell(7, 4)  # and the capture put it back


def test_bad_inputs_are_refused(sim):
    remover = sim.perception.arm_remover
    with pytest.raises(ValueError, match="background must be a 480 x 640 x 3 uint8"):
        ArmRemover(remover.silhouette, np.zeros((10, 10, 3), np.uint8))
    with pytest.raises(ValueError, match="margin"):
        ArmRemover(remover.silhouette, remover.background, margin_px=-1)
    with pytest.raises(ValueError, match="camera image"):
        remover(np.zeros((480, 640), np.uint8), sim.read_joint_state())
