"""drivers/grid_arm/motion/reach.py: every robot of the catalogue reaches all 135 cells' hover,
grasp and place top-down, away from its joint limits, on its own workspace."""

from __future__ import annotations

import dataclasses

import pytest

from lfp_baxter.core.grid import GRID, Cell
from lfp_baxter.drivers.grid_arm.motion.ik import IKSettings
from lfp_baxter.drivers.grid_arm.motion.reach import POINTS, grid_reach
from lfp_baxter.robots.description import load_robot, robot_names

# Room left to every joint limit at every point: more than the IK's own 0.02 rad keep-out, so a
# servo's overshoot or a puck seen off its cell's centre is still reachable (the SO-101's wrist,
# the tightest of the catalogue at its table's scaled heights, keeps 0.199 rad; the Panda 0.38,
# Baxter 0.34).
MIN_MARGIN_RAD = 0.1


@pytest.fixture(scope="module", params=robot_names())
def reach(request):
    return grid_reach(load_robot(request.param))


def test_every_cell_is_reached_at_hover_grasp_and_place(reach):
    assert len(reach.points) == len(list(GRID.cells())) * len(POINTS)
    assert not reach.unreached, [(p.cell, p.point) for p in reach.unreached]


def test_every_solution_keeps_room_to_the_joint_limits(reach):
    tightest = reach.tightest
    assert tightest.margin_rad >= MIN_MARGIN_RAD, tightest


def test_the_tcp_lands_within_the_ik_tolerance(reach):
    assert reach.worst_error_m <= IKSettings().position_tolerance_m


def test_a_point_out_of_reach_is_reported_not_raised():
    far = load_robot("panda")
    # A workspace moved 3 m away: nothing is reachable, and the report says so point by point.
    ws = far.workspace()
    moved = dataclasses.replace(ws, grid_centre_xy=ws.grid_centre_xy + [3.0, 0.0])
    result = grid_reach(far, workspace=moved, cells=[Cell(0, 0)])
    assert [p.point for p in result.unreached] == list(POINTS)
    with pytest.raises(ValueError, match="reaches none"):
        result.tightest
