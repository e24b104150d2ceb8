"""The catalogue's other arms in the sim, through the driver interface as Baxter is
(test_sim_driver.py): a pick-and-place with real arm motion landing where the camera says, and
retract poses, chosen by the robot's own model, that leave the puck in the camera's view."""

import numpy as np
import pytest

from lfp_baxter.core.grid import Action, Cell
from lfp_baxter.drivers.grid_arm.driver import GridArmConfig
from lfp_baxter.drivers.mujoco_sim import MujocoSimDriver, SimConfig
from tests.drivers.mujoco_sim.test_sim_driver import CORNERS, EDGES, INTERIOR

# The arms on Baxter's table, sharing its heights and retracts (the SO-101 on its scaled table
# waits for the grasp geometry scaled with the cell: docs/robots.md).
ARMS = ["panda"]
TOLERANCE_M = GridArmConfig().placement_tolerance_m
GOAL_DURATION_S = 2.5  # an adjacent-cell pick-and-place, retract to retract (docs/robots.md)


@pytest.fixture(scope="module", params=ARMS)
def driver(request):
    with MujocoSimDriver(SimConfig(robot=request.param)) as d:
        yield d


@pytest.mark.parametrize("start, action", [(Cell(0, 0), Action.RIGHT), (Cell(14, 8), Action.DOWN)])
def test_a_corner_to_its_neighbour_lands_within_the_placement_tolerance(driver, start, action):
    driver.reset_puck(start)
    outcome = driver.perform(action)
    expected = Cell(start.x + 1, start.y) if action is Action.RIGHT else Cell(start.x, start.y - 1)
    assert outcome.moved and outcome.cell == expected == driver.puck_cell
    detail = outcome.detail
    assert detail["motion"] == "arm" and detail["regrasps"] == 0, detail
    assert detail["observed_error_m"] <= TOLERANCE_M  # as the camera saw it
    assert detail["true_cell"] == expected.as_list() and detail["placement_error_m"] <= TOLERANCE_M
    attempt = detail["attempts"][0]
    assert attempt["gripper_closed_on_puck"] and attempt["trajectory_s"] <= GOAL_DURATION_S


def test_retract_poses_leave_the_puck_in_view(driver):
    # Chosen by the robot model's silhouette in the calibrated camera (nothing rendered); the
    # sim's segmentation render (its truth) checks them.
    planner = driver.planner
    for cell in CORNERS + EDGES + INTERIOR:
        fraction = driver.true_puck_visible_fraction(cell, planner.retract_pose(cell))
        assert fraction >= 0.99, (cell, fraction)
        assert np.all(np.isfinite(planner.retract_pose(cell)))
