"""The SO-101 in the sim on its own table (robots/so101/workspace.toml, Baxter's scaled by 0.45):
its camera calibrated from its empty scene, its puck measured, a pick-and-place from a corner
landing within the placement tolerance scaled to the table, as the camera sees it."""

import numpy as np
import pytest

from lfp_baxter.core.grid import Action, Cell
from lfp_baxter.drivers.mujoco_sim import MujocoSimDriver, SimConfig
from lfp_baxter.robots.description import load_robot


@pytest.fixture(scope="module")
def so101():
    with MujocoSimDriver(SimConfig(robot="so101")) as driver:  # real arm motion, the arm removed
        yield driver


def test_it_works_on_its_own_table(so101):
    ws = so101.workspace
    assert so101.robot.name == "so101" and ws.cell_size == 0.018
    assert ws.scale == pytest.approx(0.45, abs=1e-12)


def test_its_camera_is_calibrated_from_its_empty_scene(so101):
    cal, ws = so101.calibration, so101.workspace
    assert cal.points == 160 and cal.reprojection_rms_px < 0.3
    # 0.45 of what Baxter's table allows (test_camera_calibration: 2 mm): the image is the same
    assert np.linalg.norm(cal.pose.position - ws.camera.position) < 0.002 * ws.scale
    np.testing.assert_allclose(cal.grid_corners_px(ws), ws.grid_image_corners(), atol=0.3)


def test_it_measures_its_puck_at_connect(so101):
    puck = so101.describe()["puck"]
    nominal = load_robot("so101").workspace().puck_diameter
    assert puck["nominal_mm"] == pytest.approx(nominal * 1000, abs=0.01) and puck["source"].startswith("measured")
    assert puck["measured_mm"] == pytest.approx(nominal * 1000, rel=0.03)  # its 16.2 mm puck read as such
    assert puck["share_of_nominal"] == 1.0  # so it is the file's puck: the same gates as on Baxter's table


@pytest.mark.parametrize("start, action, target", [(Cell(0, 0), Action.RIGHT, Cell(1, 0)),
                                                   (Cell(14, 8), Action.DOWN, Cell(14, 7))], ids=str)
def test_a_pick_and_place_from_a_corner_lands_within_the_scaled_tolerance(so101, start, action, target):
    tolerance = so101.config.placement_tolerance_m * so101.workspace.scale
    assert tolerance == pytest.approx(0.00225)
    so101.reset_puck(start)
    outcome = so101.perform(action)
    assert outcome.cell == target and outcome.detail["regrasps"] == 0
    assert outcome.detail["observed_error_m"] <= tolerance  # as the camera sees it
    assert outcome.detail["placement_error_m"] <= tolerance  # and where the sim put it
    assert outcome.detail["attempts"][0]["gripper_closed_on_puck"]
    assert outcome.detail["attempts"][0]["trajectory_s"] < 2.5  # a grid action's motion
