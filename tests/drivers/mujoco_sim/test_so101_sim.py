"""The SO-101 in the sim on its own table (robots/so101/workspace.toml, Baxter's scaled by 0.45):
its camera calibrated from its empty scene, its puck measured, its clear posture hiding no cell
but in view, a pick-and-place from a corner landing within the placement tolerance scaled to the
table, as the camera sees it."""

import cv2
import numpy as np
import pytest

from lfp_baxter.core.grid import Action, Cell
from lfp_baxter.drivers.mujoco_sim import MujocoSimDriver, SimConfig
from lfp_baxter.drivers.zenoh_remote.conformance import Settings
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


def test_its_clear_posture_hides_no_cell_yet_shows_a_turn_of_the_wrist(so101):
    # What lfp bridge-check turns (the wrist roll) must show in the frames; the networks must
    # still see every cell: neither the robot's own mask (the arm removal's) nor what the turn
    # changes lies over the grid.
    ws, kit = so101.workspace, Settings()
    grid = np.zeros((ws.camera.height, ws.camera.width), np.uint8)
    cv2.fillConvexPoly(grid, np.round(ws.grid_image_corners()).astype(np.int32), 1)
    grid = grid.astype(bool)
    was = so101.hardware.arm_position()
    clear = np.array(so101.robot.clear_posture)
    turned = clear + np.eye(len(clear))[so101.robot.arm_joints.index("wrist_roll")] * kit.watch_rad
    try:
        so101.set_arm(clear)
        mask, at_clear = so101.perception.arm_mask(so101.hardware.joint_state()), so101.render().astype(np.int16)
        so101.set_arm(turned)
        changed = np.abs(so101.render().astype(np.int16) - at_clear).max(axis=2) > kit.pixel_threshold
    finally:
        so101.set_arm(was)
    assert mask.any() and not (mask & grid).any()
    assert changed.sum() > 10 * kit.min_changed_pixels and not (changed & grid).any(), changed.sum()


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
