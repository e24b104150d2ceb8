"""The visibility check's puck is the one the robot knows: the file's, or the one it measured."""

import numpy as np
import pytest

from lfp_baxter.calibration.perception.puck_size import MEASURED, PuckSize
from lfp_baxter.calibration.perception.puck_visibility import PuckVisibility, puck_mask
from lfp_baxter.core.grid import Cell


@pytest.fixture(scope="module")
def sim():
    from lfp_baxter.drivers.mujoco_sim import MujocoSimDriver, SimConfig

    with MujocoSimDriver(SimConfig()) as driver:
        yield driver


def test_the_puck_mask_is_drawn_at_the_diameter_given(sim):
    ws, cell = sim.workspace, Cell(7, 4)
    nominal = np.count_nonzero(puck_mask(sim.calibration, ws, cell))
    assert np.array_equal(puck_mask(sim.calibration, ws, cell), puck_mask(sim.calibration, ws, cell, ws.puck_diameter))
    for share in (0.5, 2.0):
        pixels = np.count_nonzero(puck_mask(sim.calibration, ws, cell, share * ws.puck_diameter))
        assert 0.8 * share**2 < pixels / nominal < 1.2 * share**2  # the top face grows as the square, the side less


def test_a_measured_puck_is_checked_at_its_size_and_keyed_apart(sim):
    ws = sim.workspace
    visibility = PuckVisibility(sim.perception.arm_remover, sim.calibration, ws)
    nominal_key = visibility.cache_key()
    assert nominal_key == sim.perception.cache_key()  # the nominal puck's key is today's
    cell = Cell(2, 6)  # its retract pose leaves a nominal puck in view, and hides the edge of one twice as wide
    joints = sim.read_joint_state()
    state = dict(zip(joints.names, joints.position))
    state.update(zip(sim.hardware.arm_joint_names, sim.planner.retract_pose(cell)))  # the arm beside the puck
    before = visibility.visible_fraction(cell, state)
    visibility.use_puck_size(PuckSize(2.0 * ws.puck_diameter, ws.puck_diameter, MEASURED, 2.0 * ws.puck_diameter))
    assert before >= visibility.min_fraction > visibility.visible_fraction(cell, state)
    assert visibility.cache_key() != nominal_key and "'puck_diameter_mm': 72.0" in visibility.cache_key()
    visibility.use_puck_size(PuckSize(ws.puck_diameter, ws.puck_diameter, MEASURED, 1.004 * ws.puck_diameter))
    assert visibility.cache_key() == nominal_key
    with pytest.raises(TypeError, match="PuckSize"):
        visibility.use_puck_size(0.072)
