"""The driver with a camera moved after its calibration: its views say what they checked, a small
move is followed through grid actions, a large one is one error that stays. Real MuJoCo renders."""

import pytest

from lfp_baxter.core.errors import RoomChangedError
from lfp_baxter.core.grid import Cell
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
    with open_driver("sim+kinematic+perturb=camera-shift=0.03", calibration_dir=calibration_dir) as driver:
        with pytest.raises(RoomChangedError, match=r"the camera moved 3\.\d cm and \d\.\d degrees since calibration"):
            driver.observe()
        driver.recover()
        with pytest.raises(RoomChangedError, match=r"the camera moved 3\.\d cm"):
            driver.locate_puck()
        driver.recover()
        with pytest.raises(RoomChangedError, match="recalibrate"):
            driver.perform("up")


def test_a_camera_knocked_mid_run_is_followed_from_the_view_it_moved_in(calibration_dir):
    with open_driver("sim+kinematic+perturb=camera-knock=3:1.5:4", calibration_dir=calibration_dir) as driver:
        said = []
        for cell in (Cell(3, 2), Cell(4, 2), Cell(5, 2), Cell(9, 4), Cell(12, 7)):
            driver.reset_puck(cell)
            check = driver.observe().check  # one frame, then the locator's look: another
            said.append([c["kind"] for c in check.corrections])
            assert check.camera_residual_px < 1.0
            sighting = driver.locate_puck()
            assert sighting.found and sighting.cell == cell, sighting.detail
        assert said == [[], [], ["camera-pose"], [], []]  # the knock (frame 4) said once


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
