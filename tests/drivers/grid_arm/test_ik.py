"""drivers/grid_arm/motion/ik.py: top grasps over every cell of the grid, cold and warm started."""

from __future__ import annotations

import numpy as np
import pytest

from lfp_baxter.core.errors import MotionError
from lfp_baxter.drivers.grid_arm.motion.ik import ArmIK, IKSettings
from lfp_baxter.drivers.grid_arm.motion.pick_place import GraspGeometry
from lfp_baxter.core.grid import Cell
from lfp_baxter.robots.description import load_robot

POSITION_TOL = 5e-4  # m
ANGLE_TOL = np.radians(0.5)
GEOMETRY = GraspGeometry()
HEIGHTS = {"grasp": GEOMETRY.grasp_height, "hover": GEOMETRY.hover_height}


def target(ws, cell, height: float) -> np.ndarray:
    return np.array([*ws.cell_centre_xy(cell), ws.table_top_z + height])


def rotation_angle(R_a: np.ndarray, R_b: np.ndarray) -> float:
    cos = (np.trace(R_a.T @ R_b) - 1.0) / 2.0
    return float(np.arccos(np.clip(cos, -1.0, 1.0)))


def assert_reaches(ik, arm_model, q, point) -> None:
    assert q.shape == (arm_model.nq,) and np.all(np.isfinite(q))
    lower, upper = arm_model.jnt_range[:, 0], arm_model.jnt_range[:, 1]
    assert np.all(q >= lower) and np.all(q <= upper), f"joints outside their limits: {q}"
    pose = ik.forward(q)
    error = np.linalg.norm(pose.translation() - point)
    assert error < POSITION_TOL, f"{error * 1000:.2f} mm from {point}"
    angle = rotation_angle(pose.rotation().as_matrix(), ik.grasp_rotation)
    assert angle < ANGLE_TOL, f"{np.degrees(angle):.2f} deg off the top grasp at {point}"


def test_top_grasp_rotation_points_down(ik):
    R = ik.grasp_rotation
    np.testing.assert_array_equal(R, [[-1, 0, 0], [0, 1, 0], [0, 0, -1]])  # Baxter's, as before the catalogue
    np.testing.assert_allclose(R.T @ R, np.eye(3))
    assert np.linalg.det(R) == pytest.approx(1.0)
    np.testing.assert_allclose(R[:, 2], [0, 0, -1])  # gripper z (approach) straight down


@pytest.mark.parametrize("height", HEIGHTS, ids=str)
def test_every_cell_cold_start(ws, ik, arm_model, height):
    cells = list(ws.grid.cells())
    assert len(cells) == 135
    for cell in cells:
        point = target(ws, cell, HEIGHTS[height])
        assert_reaches(ik, arm_model, ik.solve(point), point)


def test_warm_started_chain(ws, ik, arm_model):
    """Row by row, alternating direction, grasp then hover at each cell, each seeded by the last."""
    q = np.array(load_robot().ik_posture)  # the IK's own posture: its seed
    count = 0
    for y in range(ws.grid.rows):
        xs = range(ws.grid.columns) if y % 2 == 0 else reversed(range(ws.grid.columns))
        for x in xs:
            cell = Cell(x, y)
            for height in (GEOMETRY.hover_height, GEOMETRY.grasp_height, GEOMETRY.hover_height):
                point = target(ws, cell, height)
                q = ik.solve(point, seed=q)
                assert_reaches(ik, arm_model, q, point)
                count += 1
    assert count == 3 * 135


def test_warm_start_across_the_grid(ws, ik, arm_model):
    """Seeds from far-away cells (corner to opposite corner) still converge."""
    grid = ws.grid
    corners = [(0, 0), (grid.columns - 1, grid.rows - 1), (grid.columns - 1, 0), (0, grid.rows - 1), (7, 4)]
    cells = [Cell(x, y) for x, y in corners]
    q = None
    for _ in range(2):
        for cell in cells:
            point = target(ws, cell, GEOMETRY.grasp_height)
            q = ik.solve(point, seed=q)
            assert_reaches(ik, arm_model, q, point)


def test_solutions_keep_clear_of_limits(ws, ik, arm_model):
    """Results lie inside the limits minus the solver's margin (clipped, never past it)."""
    q = ik.solve(target(ws, Cell(14, 8), GEOMETRY.grasp_height))
    assert np.all(q >= ik.lower - 1e-12) and np.all(q <= ik.upper + 1e-12)
    np.testing.assert_allclose(ik.lower, arm_model.jnt_range[:, 0] + ik.settings.limit_margin_rad)


@pytest.mark.parametrize("bad", [[np.nan, 0.0, 0.0], [0.6, np.inf, 0.0], [0.6, -0.2]])
def test_bad_target_raises(ik, bad):
    with pytest.raises(MotionError, match="3 finite numbers"):
        ik.solve(bad)


def test_unreachable_target_raises(ws, ik):
    far = np.array([2.6, -0.26, ws.table_top_z])  # 2 m beyond the grid
    with pytest.raises(MotionError, match=r"no solution .* best error") as info:
        ik.solve(far)
    message = str(info.value)
    assert "right_gripper" in message and "mm" in message
    # The solver still works afterwards.
    point = target(ws, Cell(7, 4), GEOMETRY.grasp_height)
    assert np.linalg.norm(ik.forward(ik.solve(point)).translation() - point) < POSITION_TOL


@pytest.mark.parametrize("size", [6, 8])
def test_posture_of_wrong_size(arm_model, size):
    with pytest.raises(ValueError, match="posture must have 7 joints"):
        ArmIK(arm_model, np.zeros(size), "right_gripper")


def test_a_tcp_offset_puts_that_point_at_the_target(baxter, arm_model):
    """With a TCP 5 cm along the frame's z, the frame stops 5 cm short of the target, along the
    grasp's approach (z down): the TCP is on the target."""
    offset = ArmIK(arm_model, np.array(baxter.ik_posture), baxter.ik_frame, grasp_rotation=baxter.grasp_rotation,
                   tcp_offset=(0.0, 0.0, 0.05))
    point = np.array([0.64, -0.26, 0.1])
    pose = offset.forward(offset.solve(point))
    np.testing.assert_allclose(pose.translation() + pose.rotation().as_matrix() @ [0, 0, 0.05], point, atol=POSITION_TOL)
    np.testing.assert_allclose(pose.translation(), point + [0, 0, 0.05], atol=2 * POSITION_TOL)


@pytest.fixture(scope="module")
def so101():
    from lfp_baxter.robots.robot_model import load_arm_model

    robot = load_robot("so101")
    return robot, robot.workspace(), load_arm_model(robot)


def approach_angle(ik, q) -> float:
    """The angle between the IK frame's z (the approach) and the grasp rotation's."""
    z = ik.forward(q).rotation().as_matrix()[:, 2]
    return float(np.arccos(np.clip(z @ ik.grasp_rotation[:, 2], -1.0, 1.0)))


def tcp(ik, q) -> np.ndarray:
    pose = ik.forward(q)
    return pose.translation() + pose.rotation().as_matrix() @ ik.tcp_offset


def test_a_five_joint_arm_reaches_every_cell_top_down_with_the_yaw_free(so101):
    """The SO-101 (``[ik] orientation = "down-axis"``): grasp, place and hover over all 135 cells of
    its table (heights scaled to it), each seeded from the hover as the planner does, the TCP within
    0.5 mm, the approach within 0.5 degrees of straight down, inside the joint limits."""
    robot, ws, model = so101
    ik = ArmIK.for_robot(robot, model)
    assert ik.orientation == "down-axis"
    geometry = GraspGeometry.for_workspace(ws)
    yaws = []
    for cell in ws.grid.cells():
        hover_point = target(ws, cell, geometry.hover_height)
        hover = ik.solve(hover_point)
        for point, q in [(hover_point, hover)] + [
                (p, ik.solve(p, seed=hover)) for p in (target(ws, cell, h) for h in (geometry.grasp_height,
                                                                                   geometry.place_height))]:
            assert np.all(q >= model.jnt_range[:, 0]) and np.all(q <= model.jnt_range[:, 1])
            assert np.linalg.norm(tcp(ik, q) - point) < POSITION_TOL, (cell, point)
            assert approach_angle(ik, q) < ANGLE_TOL, cell
        yaws.append(rotation_angle(ik.forward(hover).rotation().as_matrix(), ik.grasp_rotation))
    assert max(yaws) > np.radians(20)  # the yaw is free indeed: the jaw turns with the arm


def test_full_orientation_on_five_joints_holds_one_yaw(so101):
    """The same arm with ``"full"``: the frame's whole rotation is the grasp rotation (what the
    down-axis mode gives up), so the mode is what changes the result."""
    robot, ws, model = so101
    full = ArmIK(model, np.array(robot.ik_posture), robot.ik_frame, IKSettings(posture_cost=robot.posture_cost),
                 grasp_rotation=robot.grasp_rotation, tcp_offset=robot.tcp_offset_m)
    down = ArmIK.for_robot(robot, model)
    point = target(ws, Cell(0, 0), GraspGeometry.for_workspace(ws).grasp_height)  # a near corner: pan -1 rad
    q_full, q_down = full.solve(point), down.solve(point)
    assert rotation_angle(full.forward(q_full).rotation().as_matrix(), full.grasp_rotation) < ANGLE_TOL
    assert rotation_angle(down.forward(q_down).rotation().as_matrix(), down.grasp_rotation) > np.radians(30)
    assert np.linalg.norm(tcp(down, q_down) - point) < POSITION_TOL
    assert abs(q_down[4]) < 0.5 * abs(q_full[4])  # wrist_roll spent holding the yaw in full mode


def test_an_unknown_orientation_is_refused(arm_model, baxter):
    with pytest.raises(ValueError, match="IK orientation must be one of .*'sideways'"):
        ArmIK(arm_model, np.array(baxter.ik_posture), baxter.ik_frame, orientation="sideways")
