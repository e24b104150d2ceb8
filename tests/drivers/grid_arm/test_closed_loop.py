"""Grid actions closed through the camera (drivers/grid_arm/closed_loop.py) on every backend.

The loop's rules on a test double of the robot (what it sees, what a move does), then the real
thing: the MuJoCo arm picking where the camera sees the puck, re-grasping after an offset grasp,
finding a puck moved behind its back, and the Zenoh client giving the sim's outcomes.
"""

import statistics

import numpy as np
import pytest

from lfp_baxter.calibration.perception.puck_locator import PuckSighting
from lfp_baxter.drivers.driver_interface import Lifecycle
from lfp_baxter.drivers.grid_arm.closed_loop import carry_puck, perform_grid_action
from lfp_baxter.core.errors import MotionError
from lfp_baxter.core.grid import GRID, Action, Cell


# -- the loop's rules, on a test double of the robot -------------------------------------------
def _sighting(ws, xy, status="found"):
    if status != "found":
        return PuckSighting(status=status, position_xy=None, cell=None, confidence=0.0, candidates=(), detail=status)
    xy = np.asarray(xy, dtype=float)
    return PuckSighting(status="found", position_xy=xy, cell=ws.nearest_cell(xy)[0], confidence=1.0,
                        candidates=(xy,), detail="")


class _Table:
    """A puck on a table; each move lands it where ``landings`` says (an offset from the aim)."""

    def __init__(self, ws, xy, landings):
        self.ws, self.xy, self.landings, self.moves = ws, np.asarray(xy, dtype=float), list(landings), []

    def look(self):
        return _sighting(self.ws, self.xy)

    def move(self, cell, grasp_xy, target):
        self.moves.append((cell, np.asarray(grasp_xy).copy(), target))
        self.xy = self.ws.cell_centre_xy(target) + np.asarray(self.landings.pop(0))
        return {"gripper_closed_on_puck": True}


def test_a_miss_gets_one_regrasp_from_where_the_puck_is_seen(ws):
    start_xy = ws.cell_centre_xy(Cell(4, 4)) + [0.006, -0.003]
    table = _Table(ws, start_xy, landings=[(0.009, 0.0), (0.001, 0.0)])
    outcome = perform_grid_action(Action.RIGHT, GRID, ws, 0.005, table.look, table.move)
    assert (outcome.start, outcome.cell, outcome.moved) == (Cell(4, 4), Cell(5, 4), True)
    assert outcome.detail["regrasps"] == 1
    first, second = table.moves
    np.testing.assert_allclose(first[1], start_xy)  # picked where it was seen, not the cell centre
    np.testing.assert_allclose(second[1], ws.cell_centre_xy(Cell(5, 4)) + [0.009, 0.0])
    assert outcome.detail["observed_error_m"] == pytest.approx(0.001)


def test_a_second_miss_is_a_motion_error_naming_both_positions(ws):
    table = _Table(ws, ws.cell_centre_xy(Cell(4, 4)), landings=[(0.009, 0.0), (0.0, 0.008)])
    with pytest.raises(MotionError) as caught:
        perform_grid_action(Action.RIGHT, GRID, ws, 0.005, table.look, table.move)
    x, y = (ws.cell_centre_xy(Cell(5, 4)) + [0.009, 0.0]) * 1000
    x2, y2 = (ws.cell_centre_xy(Cell(5, 4)) + [0.0, 0.008]) * 1000
    assert f"({x:.1f}, {y:.1f}) mm" in str(caught.value) and f"({x2:.1f}, {y2:.1f}) mm" in str(caught.value)
    assert len(table.moves) == 2


def test_no_puck_in_view_is_a_motion_error_and_nothing_moves(ws):
    moves = []
    with pytest.raises(MotionError, match="does not see the puck"):
        perform_grid_action(Action.UP, GRID, ws, 0.005, lambda: _sighting(ws, None, "none"),
                            lambda *a: moves.append(a) or {})
    assert moves == []


def test_a_puck_the_arm_hides_is_looked_for_again_with_the_arm_clear(ws):
    table = _Table(ws, ws.cell_centre_xy(Cell(4, 4)), landings=[(0.0, 0.0)])
    hidden = {"now": False}
    real_move = table.move

    def move(*args):  # after the move the arm rests over the puck until it is swung clear
        hidden["now"] = True
        return real_move(*args)

    def look():
        return _sighting(ws, None, "none") if hidden["now"] else table.look()

    def clear_view():
        hidden["now"] = False

    outcome = perform_grid_action(Action.UP, GRID, ws, 0.005, look, move, clear_view)
    assert outcome.cell == Cell(4, 5) and len(outcome.detail["looked_again_with_the_arm_clear"]) == 1
    hidden["now"] = True  # and without a way to clear the view, an unseen puck is a MotionError
    with pytest.raises(MotionError, match="does not see the puck"):
        perform_grid_action(Action.UP, GRID, ws, 0.005, look, move)


def test_carrying_the_puck_to_any_cell_picks_it_where_seen_and_leaves_a_placed_one_alone(ws):
    table = _Table(ws, ws.cell_centre_xy(Cell(1, 7)) + [0.004, 0.011], landings=[(0.001, -0.002)])
    detail = carry_puck(Cell(12, 2), ws, 0.005, table.look, table.move)
    assert [(m[0], m[2]) for m in table.moves] == [(Cell(1, 7), Cell(12, 2))]
    assert detail["observed_error_m"] == pytest.approx(np.hypot(0.001, 0.002))
    again = carry_puck(Cell(12, 2), ws, 0.005, table.look, table.move)  # already there: no motion
    assert len(table.moves) == 1 and again["attempts"] == []


def test_a_move_off_the_grid_is_blocked_from_the_seen_cell(ws):
    table = _Table(ws, ws.cell_centre_xy(Cell(0, 3)), landings=[])
    outcome = perform_grid_action(Action.LEFT, GRID, ws, 0.005, table.look, table.move)
    assert outcome.blocked and outcome.start == outcome.cell == Cell(0, 3) and table.moves == []


# -- the MuJoCo arm ------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def sim():
    from lfp_baxter.drivers.mujoco_sim import MujocoSimDriver, SimConfig

    with MujocoSimDriver(SimConfig()) as driver:
        yield driver


class _OffsetOnce:
    """A locator whose next sighting is off by ``offset`` (a calibration error, say): the grasp
    that follows aims that far from the puck's centre."""

    def __init__(self, locator, offset):
        self.locator, self.offset = locator, np.asarray(offset, dtype=float)

    def locate(self, image):
        sighting = self.locator.locate(image)
        if self.offset is None or not sighting.found:
            return sighting
        xy, self.offset = sighting.position_xy + self.offset, None
        return PuckSighting("found", xy, sighting.cell, sighting.confidence, (xy,), "offset by the test")


@pytest.mark.parametrize("offset", [(0.010, 0.0), (0.0, -0.012), (-0.0085, 0.0085)])
def test_a_grasp_offset_by_up_to_12_mm_ends_within_tolerance_through_the_regrasp(sim, offset):
    sim.reset_puck(Cell(6, 4))
    real = sim.perception.locator
    sim.perception.locator = _OffsetOnce(real, offset)
    try:
        outcome = sim.perform(Action.UP)
    finally:
        sim.perception.locator = real
    assert sim.state is Lifecycle.ACTIVE
    assert outcome.cell == Cell(6, 5) and outcome.detail["regrasps"] == 1, outcome.detail
    first = outcome.detail["attempts"][0]
    assert first["error_m"] > 0.005  # the first move left it off centre (or closed on air), seen so
    if np.hypot(*offset) <= 0.010:  # well inside the fingers: held, and carried off centre
        assert first["gripper_closed_on_puck"]
    assert outcome.detail["placement_error_m"] <= 0.005  # the sim's truth agrees with the camera
    assert sim.true_puck_cell()[0] == Cell(6, 5)


def test_a_gripper_closed_on_air_is_no_fault_and_the_regrasp_finds_the_puck(sim):
    sim.reset_puck(Cell(9, 2))
    real = sim.perception.locator
    sim.perception.locator = _OffsetOnce(real, (0.0, 0.03))  # the first grasp misses the puck by 3 cm
    try:
        outcome = sim.perform(Action.LEFT)
    finally:
        sim.perception.locator = real
    first, second = outcome.detail["attempts"]
    assert not first["gripper_closed_on_puck"] and second["gripper_closed_on_puck"]
    assert first["seen_after"]["cell"] == [9, 2]  # the camera saw the puck still where it was
    assert outcome.cell == Cell(8, 2) == sim.true_puck_cell()[0] and sim.state is Lifecycle.ACTIVE


def test_a_puck_moved_behind_the_drivers_back_is_found_and_picked_where_it_is(sim, ws):
    sim.reset_puck(Cell(2, 2))
    sim.move_puck_by_hand(ws.cell_centre_xy(Cell(11, 6)) + [0.006, -0.005])  # the driver is not told
    outcome = sim.perform(Action.DOWN)
    assert outcome.start == Cell(11, 6) and outcome.cell == Cell(11, 5) == sim.true_puck_cell()[0]
    grasp = np.asarray(outcome.detail["attempts"][0]["grasp_at_xy"])
    assert np.linalg.norm(grasp - (ws.cell_centre_xy(Cell(11, 6)) + [0.006, -0.005])) < 0.003


def test_placements_are_well_inside_the_tolerance_the_driver_enforces(sim):
    # The driver accepts 5 mm; the arm, picking where the camera sees the puck, does much better.
    rng = np.random.default_rng(3)
    sim.reset_puck(Cell(7, 4))
    placement, located = [], []
    for _ in range(8):
        cell = sim.puck_cell
        moves = [a for a in Action if GRID.step(cell, a)[1]]
        outcome = sim.perform(moves[rng.integers(len(moves))])
        assert outcome.cell == sim.true_puck_cell()[0]  # the camera and the truth agree on the cell
        placement.append(outcome.detail["placement_error_m"])
        located.append(outcome.detail["locator_error_m"])
    assert statistics.median(placement) <= 0.002, placement
    assert max(placement) <= 0.004, placement
    assert statistics.median(located) <= 0.002 and max(located) <= 0.004, located


# -- the Zenoh client: the same outcomes as the sim in-process ---------------------------------
def test_the_remote_client_gives_the_same_outcomes_as_the_sim_in_process(sim):
    from lfp_baxter.drivers.registry import open_driver
    from lfp_baxter.drivers.zenoh_remote.bridge.process import free_port, start_bridge, stop_bridge

    actions = [Action.UP, Action.RIGHT, Action.RIGHT, Action.DOWN, Action.LEFT]
    start = Cell(3, 2)
    sim.reset_puck(start)
    local = [sim.perform(a) for a in actions]
    port = free_port()
    proc = start_bridge(port, "closedloop", "--realtime-factor", "0")  # as fast as the sim runs
    try:
        with open_driver(f"zenoh://127.0.0.1:{port}/closedloop") as remote:
            remote.reset_puck(start)
            far = [remote.perform(a) for a in actions]
    finally:
        stop_bridge(proc)
    assert [(o.start, o.cell, o.moved) for o in far] == [(o.start, o.cell, o.moved) for o in local]
    for near, away in zip(local, far):
        assert abs(near.detail["observed_error_m"] - away.detail["observed_error_m"]) < 0.002
