"""The driver's start-up measurement of its puck, on the simulated Baxter (real MuJoCo renders).

``sim+perturb=puck-size=F`` puts a puck of F times the workspace file's diameter on the table;
the robot is told only the file's. It measures its puck at connect, says so in ``describe()``,
locates it and (arm mode) carries it to the next cell.
"""

import json

import numpy as np
import pytest

from lfp_baxter.core.errors import DriverError
from lfp_baxter.core.grid import Action, Cell
from lfp_baxter.drivers.registry import open_driver


@pytest.mark.parametrize("share, act", [(0.5, False), (0.75, True), (1.5, True), (2.0, False)])
def test_a_puck_of_another_size_is_measured_at_start_up_and_handled(share, act):
    with open_driver(f"sim+perturb=puck-size={share:g}") as driver:
        puck = json.loads(json.dumps(driver.describe()["puck"]))  # stored with episodes and results
        true_mm = share * driver.workspace.puck_diameter * 1000
        assert puck["source"] == "measured at start-up" and puck["nominal_mm"] == 36.0
        assert abs(puck["diameter_mm"] / true_mm - 1.0) <= 0.03 and abs(puck["share_of_nominal"] - share) <= 0.03 * share
        sighting = driver.locate_puck()
        assert sighting.found and sighting.cell == Cell(0, 0), sighting.detail
        assert np.linalg.norm(sighting.position_xy - driver.puck_position()[:2]) <= 0.002
        if act:
            outcome = driver.perform(Action.RIGHT)
            assert outcome.cell == Cell(1, 0) and outcome.detail["true_cell"] == [1, 0], outcome.detail
            assert outcome.detail["placement_error_m"] <= 0.005


def test_the_nominal_puck_is_measured_and_is_the_files_puck():
    with open_driver("sim+kinematic") as driver:
        puck = driver.describe()["puck"]
        assert puck["diameter_mm"] == 36.0 and puck["share_of_nominal"] == 1.0 and puck["source"] == "measured at start-up"
        assert abs(puck["measured_mm"] - 36.0) <= 0.5
        assert driver.perception.puck_size.is_nominal and "puck_diameter_mm" not in driver.perception.cache_key()


def test_no_puck_in_view_at_start_up_is_a_clear_error():
    from lfp_baxter.drivers.grid_arm.driver import GridArmConfig, GridArmDriver
    from lfp_baxter.drivers.mujoco_sim.hardware import MujocoHardware
    from lfp_baxter.robots.workspace import load_workspace

    class PuckOffTheTable(MujocoHardware):
        def open(self) -> None:
            super().open()
            self.move_puck_by_hand([0.0, 3.0])  # far outside the camera's view

    driver = GridArmDriver(PuckOffTheTable(load_workspace()), GridArmConfig(motion="kinematic"))
    with pytest.raises(DriverError, match=r"could not measure its puck at start-up: the camera sees no puck to "
                                          r"measure \(one whole puck of 45%-220% of the workspace file's 36.0 mm\)"):
        driver.connect()


def test_a_room_changed_at_the_first_frame_keeps_the_files_puck_and_says_why():
    # the camera knocked before the robot's first look: the whole view differs from the
    # calibrated room, which is for the room's watch to judge, not a puck of another size
    with open_driver("sim+kinematic+perturb=camera-knock=0:2:0") as driver:
        puck = driver.describe()["puck"]
        assert puck["diameter_mm"] == 36.0 and puck["measured_mm"] is None
        assert puck["source"].startswith("the workspace file's (not measured): the camera sees no puck to measure")
