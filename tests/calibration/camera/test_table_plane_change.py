"""The table plane carried between two camera poses, on MuJoCo renders of the empty table from two poses."""

import numpy as np
import pytest

from lfp_baxter.calibration.camera.table_plane_change import (ViewRegistration, carry_frame, register,
                                                               table_plane_change)
from lfp_baxter.calibration.camera.table_view import grid_corners_px
from lfp_baxter.core.grid import Cell
from lfp_baxter.drivers.registry import open_driver


@pytest.fixture(scope="module")
def two_views():
    """(calibration, puck frame) of the nominal camera and of one shifted 4 mm, each calibrated itself."""
    views = []
    for spec in ("sim+kinematic", "sim+kinematic+perturb=camera-shift=0.004"):
        with open_driver(spec) as driver:
            driver.reset_puck(Cell(5, 5))
            views.append((driver.calibration, driver.hardware.camera_frame().image))
    return views


def _grid(ws, calibration):
    corners = grid_corners_px(calibration.info, calibration.pose, ws)
    (u0, v0), (u1, v1) = np.floor(corners.min(axis=0)).astype(int), np.ceil(corners.max(axis=0)).astype(int)
    return np.s_[v0 : v1 + 1, u0 : u1 + 1]


def test_the_same_pose_changes_nothing(two_views, ws):
    cal = two_views[0][0]
    np.testing.assert_allclose(table_plane_change(cal.info, cal.pose, cal.pose, ws.table_top_z), np.eye(3), atol=1e-12)


def test_the_grid_s_corners_are_carried_to_where_the_other_pose_sees_them(two_views, ws):
    (here, _), (there, _) = two_views
    change = table_plane_change(here.info, here.pose, there.pose, ws.table_top_z)
    corners = grid_corners_px(here.info, here.pose, ws)
    carried = corners @ change[:, :2].T + change[:, 2]
    carried = carried[:, :2] / carried[:, 2:]
    np.testing.assert_allclose(carried, grid_corners_px(there.info, there.pose, ws), atol=1e-3)


def test_the_empty_scene_carried_is_the_moved_camera_s_own(two_views, ws):
    (here, _), (there, _) = two_views
    carried = carry_frame(here.info, here.background, here.pose, there.pose, ws.table_top_z)
    grid = _grid(ws, there)
    error = np.abs(carried[grid].astype(int) - there.background[grid]).mean()
    unmoved = np.abs(here.background[grid].astype(int) - there.background[grid]).mean()
    assert error < 0.25 * unmoved, (error, unmoved)


def test_registration_carries_the_puck_and_keeps_the_empty_table_exact(two_views, ws):
    (here, frame_here), (there, frame_there) = two_views
    change = table_plane_change(here.info, there.pose, here.pose, ws.table_top_z)
    registration = ViewRegistration(change, there.background, here.background)
    registered = registration(frame_there)
    grid = _grid(ws, here)
    plain = register(frame_there, change, here.background)
    assert np.abs(registered[grid].astype(int) - frame_here[grid]).mean() < 0.5 * np.abs(
        plain[grid].astype(int) - frame_here[grid]).mean()
    puck = np.abs(frame_here.astype(int) - here.background).max(axis=2) > 60  # where the puck is in the view
    assert np.abs(registered[puck].astype(int) - frame_here[puck]).mean() < 20
    assert (registered[~puck] == here.background[~puck]).mean() > 0.97
