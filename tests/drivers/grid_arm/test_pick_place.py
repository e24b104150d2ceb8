"""drivers/grid_arm/motion/pick_place.py: one grid action as a timed pick-and-place of the right arm."""

from __future__ import annotations

import numpy as np
import pytest

from lfp_baxter.core.errors import MotionError
from lfp_baxter.drivers.grid_arm.motion.pick_place import GraspGeometry, PickPlacePlanner
from lfp_baxter.drivers.grid_arm.motion.joint_planning import check_trajectory_within_limits
from lfp_baxter.drivers.grid_arm.motion.limits import arm_joint_limits
from lfp_baxter.core.grid import Action, Cell
from lfp_baxter.robots.description import load_robot

GOAL_DURATION_S = 2.5  # the longest simulated duration an adjacent-cell action may take
POINT_TOL = 1e-3  # m
WAYPOINTS = ("now", "above_start", "grasp", "above_target", "place", "retract")

# (start cell, action): corners, edges and the interior, every direction.
MOVES = [
    (Cell(0, 0), Action.RIGHT), (Cell(0, 0), Action.UP),
    (Cell(14, 8), Action.LEFT), (Cell(14, 8), Action.DOWN),
    (Cell(0, 8), Action.RIGHT), (Cell(14, 0), Action.UP),
    (Cell(7, 0), Action.UP), (Cell(7, 8), Action.LEFT), (Cell(0, 4), Action.DOWN), (Cell(14, 4), Action.LEFT),
    (Cell(7, 4), Action.UP), (Cell(7, 4), Action.DOWN), (Cell(7, 4), Action.LEFT), (Cell(7, 4), Action.RIGHT),
    (Cell(3, 6), Action.RIGHT), (Cell(11, 2), Action.DOWN),
]


@pytest.fixture(scope="module")
def limits(ws, arm_model):
    return arm_joint_limits(load_robot(), arm_model)


@pytest.fixture(scope="module")
def planner(ik, limits, ws):
    return PickPlacePlanner(ik, limits, ws, clear_posture=load_robot().clear_posture)


@pytest.fixture(scope="module")
def plans(planner, ws):
    """Each sampled move planned from where the arm rests: the retract pose of the start cell."""
    result = {}
    for start, action in MOVES:
        target, moved = ws.grid.step(start, action)
        assert moved, f"test setup: {action.value} from {start} leaves the grid"
        q_now = planner.retract_pose(start)
        result[(start, action)] = (q_now, planner.plan(q_now, start, target))
    return result


def ids(move) -> str:
    return f"{move[0].x}-{move[0].y}-{move[1].value}"


def sample_index(trajectory, t: float) -> int:
    i = int(np.argmin(np.abs(trajectory.times - t)))
    assert abs(trajectory.times[i] - t) < 1e-9, f"no trajectory sample at t = {t}"
    return i


def gripper_at(ik, trajectory, t: float) -> np.ndarray:
    return ik.forward(trajectory.positions[sample_index(trajectory, t)]).translation()


@pytest.mark.parametrize("move", MOVES, ids=ids)
def test_plan_structure_and_limits(plans, limits, ws, move):
    q_now, plan = plans[move]
    start, action = move
    assert plan.start == start and plan.target == ws.grid.target(start, action)
    assert plan.waypoint_names == WAYPOINTS
    times = plan.motion.waypoint_times
    assert len(times) == len(WAYPOINTS) and times[0] == 0.0
    assert np.all(np.diff(times) > 0)  # every waypoint is a distinct stop, in this order
    assert 0.0 < plan.grasp_time < plan.release_time < plan.duration
    trajectory = plan.motion.trajectory
    assert trajectory.joint_names == limits.names
    check_trajectory_within_limits(trajectory, limits)  # raises MotionError on any excess
    assert np.all(trajectory.positions >= limits.lower) and np.all(trajectory.positions <= limits.upper)
    np.testing.assert_allclose(trajectory.positions[0], q_now, atol=1e-12)
    np.testing.assert_allclose(trajectory.velocities[[0, -1]], 0.0, atol=1e-12)


@pytest.mark.parametrize("move", MOVES, ids=ids)
def test_waypoints_put_the_gripper_where_they_say(plans, planner, ik, move):
    q_now, plan = plans[move]
    g = planner.geometry
    trajectory = plan.motion.trajectory
    expected = {
        "now": ik.forward(q_now).translation(),
        "above_start": planner.gripper_point(plan.start, g.hover_height),
        "grasp": planner.gripper_point(plan.start, g.grasp_height),
        "above_target": planner.gripper_point(plan.target, g.hover_height),
        "place": planner.gripper_point(plan.target, g.place_height),
        "retract": planner.retract_point(plan.target),
    }
    for name, t in zip(plan.waypoint_names, plan.motion.waypoint_times):
        error = np.linalg.norm(gripper_at(ik, trajectory, t) - expected[name])
        assert error < POINT_TOL, f"{name}: gripper {error * 1000:.2f} mm off"
    # The events: grasp over the start cell, release over the target, at their heights.
    grasp = planner.gripper_point(plan.start, g.grasp_height)
    place = planner.gripper_point(plan.target, g.place_height)
    assert np.linalg.norm(gripper_at(ik, trajectory, plan.grasp_time) - grasp) < POINT_TOL
    assert np.linalg.norm(gripper_at(ik, trajectory, plan.release_time) - place) < POINT_TOL
    assert np.linalg.norm(gripper_at(ik, trajectory, plan.grasp_time + g.dwell_s) - grasp) < POINT_TOL
    assert np.linalg.norm(gripper_at(ik, trajectory, plan.release_time - g.dwell_s) - place) < POINT_TOL


@pytest.mark.parametrize("move", MOVES, ids=ids)
def test_arm_rests_during_the_dwells(plans, planner, move):
    _, plan = plans[move]
    dwell = planner.geometry.dwell_s
    trajectory = plan.motion.trajectory
    for begin in (plan.grasp_time, plan.release_time - dwell):
        inside = (trajectory.times >= begin - 1e-9) & (trajectory.times <= begin + dwell + 1e-9)
        assert inside.sum() >= 2  # samples at both ends of the pause
        span = trajectory.times[inside]
        assert span[0] == pytest.approx(begin) and span[-1] == pytest.approx(begin + dwell)
        np.testing.assert_array_equal(trajectory.velocities[inside], 0.0)
        np.testing.assert_array_equal(trajectory.accelerations[inside], 0.0)
        held = trajectory.positions[inside]
        np.testing.assert_array_equal(held, np.broadcast_to(held[0], held.shape))
    # Outside the pauses the arm does move (the dwell is not the whole plan).
    assert np.abs(trajectory.velocities).max() > 0.1


def test_adjacent_moves_meet_the_duration_goal(plans):
    durations = {ids(move): plan.duration for move, (_, plan) in plans.items()}
    slow = {name: round(d, 3) for name, d in durations.items() if d > GOAL_DURATION_S}
    assert not slow, f"adjacent-cell actions over {GOAL_DURATION_S} s: {slow}"


# -- retract choice ------------------------------------------------------------------------------

CELL = Cell(7, 4)  # every retract candidate is reachable here


@pytest.mark.parametrize("k", [0, 1, 3, 7, len(GraspGeometry().retract_candidates) - 1])
def test_retract_takes_the_first_visible_candidate(ik, limits, ws, k):
    calls = []

    def puck_visible(cell, q):
        calls.append((cell, np.array(q)))
        return len(calls) > k

    planner = PickPlacePlanner(ik, limits, ws, puck_visible=puck_visible)
    candidates = planner.geometry.retract_candidates
    point = planner.retract_point(CELL)
    dx, dy, height = candidates[k]
    np.testing.assert_allclose(point, planner.gripper_point(CELL, height, dx, dy), atol=1e-12)
    assert len(calls) == k + 1
    # Each call was asked about the candidates in order, with the arm's pose for that candidate.
    for (cell, q), (cdx, cdy, ch) in zip(calls, candidates):
        assert cell == CELL
        reached = ik.forward(q).translation()
        assert np.linalg.norm(reached - planner.gripper_point(CELL, ch, cdx, cdy)) < POINT_TOL
    # Chosen once per cell.
    np.testing.assert_array_equal(planner.retract_point(CELL), point)
    assert len(calls) == k + 1
    assert CELL in planner.known_retracts()


def test_retract_without_callback_is_the_first_candidate(planner):
    dx, dy, height = planner.geometry.retract_candidates[0]
    np.testing.assert_allclose(planner.retract_point(CELL), planner.gripper_point(CELL, height, dx, dy))


def test_no_visible_retract_raises(ik, limits, ws):
    refused = []

    def never_visible(cell, q):
        refused.append(cell)
        return False

    planner = PickPlacePlanner(ik, limits, ws, puck_visible=never_visible)
    with pytest.raises(MotionError, match=r"no retract point .* \(7, 4\) visible"):
        planner.retract_point(CELL)
    assert len(refused) == len(planner.geometry.retract_candidates)
    with pytest.raises(MotionError):
        planner.plan(np.array(load_robot().ik_posture), Cell(7, 3), CELL)


def test_the_grasp_geometry_scales_with_the_table(ws, planner):
    """On Baxter's table (the reference, scale 1) the planner's geometry is the defaults exactly;
    on the SO-101's every height and retract offset is 0.45 of them, the dwell unchanged."""
    assert GraspGeometry.for_workspace(ws) == GraspGeometry() and planner.geometry == GraspGeometry()
    small = GraspGeometry.for_workspace(load_robot("so101").workspace())
    reference = GraspGeometry()
    for name in ("grasp_height", "place_height", "hover_height"):
        assert getattr(small, name) == pytest.approx(0.45 * getattr(reference, name), abs=1e-12), name
    np.testing.assert_allclose(small.retract_candidates, 0.45 * np.array(reference.retract_candidates), atol=1e-12)
    assert small.dwell_s == reference.dwell_s
    assert small.place_height > small.grasp_height  # still above the grasp: the puck drops, never into the table
