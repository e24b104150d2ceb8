"""The driver on the simulated Baxter (real MuJoCo renders) as its room changes: a camera moved
after its calibration (its views say what they checked, a small move is followed through grid
actions, a large one is one error that stays), and a puck of another size than the workspace
file's (``sim+perturb=puck-size=F``), which the robot measures at connect, says so in
``describe()``, locates and (arm mode) carries to the next cell."""

import json

import numpy as np
import pytest

from lfp_baxter.core.errors import DriverError, RoomChangedError
from lfp_baxter.core.grid import Action, Cell
from lfp_baxter.drivers.registry import open_driver


@pytest.fixture(scope="module")
def calibration_dir(tmp_path_factory):
    folder = tmp_path_factory.mktemp("cal")
    with open_driver("sim+kinematic") as driver:
        driver.calibration.save(folder)
    return folder


def test_every_view_carries_the_camera_s_check(calibration_dir):
    with open_driver("sim+kinematic", calibration_dir=calibration_dir) as driver:
        first, again = driver.observe(), driver.observe()  # the second: the same scene, its image kept
        for observation in (first, again):
            assert observation.check.camera_residual_px < 0.5 and observation.check.corrections == ()


def test_grid_actions_go_on_with_the_camera_knocked_by_a_few_pixels(calibration_dir):
    with open_driver("sim+perturb=camera-shift=0.004", calibration_dir=calibration_dir) as driver:
        driver.reset_puck(Cell(6, 4))
        for action, cell in (("right", Cell(7, 4)), ("up", Cell(7, 5))):
            outcome = driver.perform(action)  # the arm removed, and retracts chosen, on the pose found
            assert outcome.cell == cell and outcome.detail["true_cell"] == [cell.x, cell.y]
        corrections = driver.observe().check.corrections  # every correction since the last view given out
        assert [c["kind"] for c in corrections] == ["camera-pose"]
        assert 0.2 < corrections[0]["moved_cm"] < 0.7
        assert driver.observe().check.corrections == ()


def test_a_camera_moved_past_the_limit_is_one_error_that_recover_does_not_clear(calibration_dir):
    # moved before the robot connects: its start-up looks (the puck's measurement) say so
    with pytest.raises(RoomChangedError, match=r"the camera moved 3\.\d cm and \d\.\d degrees since calibration"):
        with open_driver("sim+kinematic+perturb=camera-shift=0.03", calibration_dir=calibration_dir):
            pass
    # moved once it works (frame 3: after the start-up looks): the view it happened in says so
    with open_driver("sim+kinematic+perturb=camera-knock=40:4:3",
                     calibration_dir=calibration_dir) as driver:
        driver.observe()
        with pytest.raises(RoomChangedError, match=r"the camera moved \d\.\d cm and \d\.\d degrees since calibration"):
            driver.observe()
        driver.recover()
        with pytest.raises(RoomChangedError, match=r"the camera moved \d\.\d cm"):  # the same error again
            driver.locate_puck()
        driver.recover()
        with pytest.raises(RoomChangedError, match="recalibrate"):
            driver.perform("up")


def test_a_camera_knocked_mid_run_is_followed_from_the_view_it_moved_in(calibration_dir):
    # frames 0-1: the start-up looks; then two a cell: the knock at frame 6 is the third cell's first
    with open_driver("sim+kinematic+perturb=camera-knock=3:1.5:6", calibration_dir=calibration_dir) as driver:
        said = []
        for cell in (Cell(3, 2), Cell(4, 2), Cell(5, 2), Cell(9, 4), Cell(12, 7)):
            driver.reset_puck(cell)
            check = driver.observe().check  # one frame, then the locator's look: another
            said.append([c["kind"] for c in check.corrections])
            assert check.camera_residual_px < 1.0
            sighting = driver.locate_puck()
            assert sighting.found and sighting.cell == cell, sighting.detail
        assert said == [[], [], ["camera-pose"], [], []]  # the knock (frame 6) said once


def test_grid_actions_after_a_knock_mid_run_start_as_before(calibration_dir):
    with open_driver("sim+perturb=camera-knock=3:1:3", calibration_dir=calibration_dir) as driver:
        driver.reset_puck(Cell(6, 4))
        for action, cell in (("right", Cell(7, 4)), ("up", Cell(7, 5)), ("left", Cell(6, 5)), ("down", Cell(6, 4))):
            outcome = driver.perform(action)
            assert outcome.cell == cell and outcome.detail["true_cell"] == [cell.x, cell.y]
        (correction,) = driver.observe().check.corrections
        assert 0.5 < correction["turned_deg"] < 1.5


def test_a_knock_past_the_limit_mid_run_raises_from_the_view_it_happened_in(calibration_dir):
    with open_driver("sim+kinematic+perturb=camera-knock=40:4:4", calibration_dir=calibration_dir) as driver:
        assert driver.observe().check.corrections == ()  # before the knock: all is well
        with pytest.raises(RoomChangedError, match=r"the camera moved \d+\.\d cm and 4\.\d degrees since calibration"):
            for cell in (Cell(3, 3), Cell(4, 4), Cell(5, 5), Cell(6, 6)):
                driver.reset_puck(cell)
                driver.observe()
        driver.recover()
        with pytest.raises(RoomChangedError, match="recalibrate"):
            driver.locate_puck()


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


def test_a_camera_knocked_before_the_first_look_is_followed_before_the_puck_is_measured():
    # the camera's watch corrects the pose in the start-up looks themselves: the puck is measured
    # in views registered into the calibrated camera's, as the file's puck
    with open_driver("sim+kinematic+perturb=camera-knock=0:2:0") as driver:
        puck = driver.describe()["puck"]
        assert puck["diameter_mm"] == 36.0 and puck["source"] == "measured at start-up"
        assert abs(puck["measured_mm"] / 36.0 - 1.0) <= 0.03
