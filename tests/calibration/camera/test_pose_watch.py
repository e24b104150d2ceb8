"""The camera's pose watched view by view, on real MuJoCo renders: a calibration made on the
nominal sim, frames of a camera moved after it."""

import numpy as np
import pytest

from lfp_baxter.calibration.camera.pose_watch import (LOST_AFTER_VIEWS, MAX_MOVE_M, RESIDUAL_LIMIT_PX,
                                                       CameraPoseWatch, pose_change)
from lfp_baxter.core.errors import RoomChangedError
from lfp_baxter.core.grid import Cell
from lfp_baxter.drivers.registry import open_driver

MOVES = ("camera-shift=0.003", "camera-shift=0.004", "camera-tilt=1", "camera-tilt=2", "camera-shift=0.03")


def _frame(spec):
    with open_driver(spec) as driver:  # the sim calibrates its camera as it is when it connects
        driver.reset_puck(Cell(3, 2))
        return driver.hardware.camera_frame().image, driver.calibration


@pytest.fixture(scope="module")
def scenes():
    nominal, calibration = _frame("sim+kinematic")
    frames = {"nominal": nominal}
    truth = {}
    for move in MOVES:
        frames[move], truth[move] = _frame(f"sim+kinematic+perturb={move}")  # and the moved camera calibrated
    return calibration, frames, truth


def test_an_unmoved_camera_is_checked_and_left_as_it_is(scenes, ws):
    calibration, frames, _ = scenes
    watch = CameraPoseWatch(calibration, ws)
    for _ in range(3):
        check = watch.check(frames["nominal"])
        assert check.correction is None and check.residual.residual_px < RESIDUAL_LIMIT_PX / 2
    assert not watch.moved and watch.pose is calibration.pose


# each move's size as the perturbation makes it (cm, degrees), and how well one view's pose can tell
# it (a few millimetres and 0.2 degrees: from above, a small shift and a small turn look alike)
SIZES = {"camera-shift=0.003": (0.3, 0.0), "camera-shift=0.004": (0.4, 0.0), "camera-tilt=1": (0.0, 1.0),
         "camera-tilt=2": (0.0, 2.0)}


@pytest.mark.parametrize("move", sorted(SIZES))
def test_a_small_move_is_corrected_and_said_with_its_size(scenes, ws, move):
    calibration, frames, truth = scenes
    watch = CameraPoseWatch(calibration, ws)
    check = watch.check(frames[move])
    correction = check.correction
    assert correction is not None and correction["kind"] == "camera-pose"
    assert check.residual.residual_px < RESIDUAL_LIMIT_PX
    moved_cm, turned_deg = SIZES[move]
    assert correction["moved_cm"] == pytest.approx(moved_cm, abs=0.3)
    assert correction["turned_deg"] == pytest.approx(turned_deg, abs=0.2)
    # and as close to the pose the moved camera's own calibration finds as that is to the truth
    assert pose_change(truth[move].pose, watch.pose)[0] < 0.003
    assert correction["step_cm"] == correction["moved_cm"]  # the first step is the whole move
    assert correction["residual_before_px"] is None or correction["residual_before_px"] > RESIDUAL_LIMIT_PX
    again = watch.check(frames[move])  # the new pose holds: nothing more to correct
    assert again.correction is None and watch.moved
    back = watch.check(frames["nominal"])  # and the camera put back is followed back
    assert back.correction["moved_cm"] < 0.1 and back.correction["step_cm"] == pytest.approx(correction["moved_cm"], abs=0.1)


def test_a_move_past_the_limit_raises_naming_its_size_and_keeps_raising(scenes, ws):
    calibration, frames, _ = scenes
    watch = CameraPoseWatch(calibration, ws)
    assert 100 * MAX_MOVE_M < 3.0
    with pytest.raises(RoomChangedError, match=r"the camera moved 3\.\d cm and 0\.\d degrees since calibration.*recalibrate"):
        watch.check(frames["camera-shift=0.03"])
    with pytest.raises(RoomChangedError, match="the camera moved 3"):
        watch.check(frames["nominal"])  # nothing is right until recalibrated, even the old view


def test_a_grid_moved_and_not_found_is_lost_after_a_few_views(scenes, ws):
    calibration, frames, _ = scenes
    watch = CameraPoseWatch(calibration, ws)
    table = np.median(frames["nominal"].reshape(-1, 3), axis=0).astype(np.uint8)
    bare = np.broadcast_to(table, frames["nominal"].shape).copy()  # the table without its grid
    for _ in range(LOST_AFTER_VIEWS - 1):
        assert watch.check(bare).correction is None  # a passing cover: not yet lost
    with pytest.raises(RoomChangedError, match="the camera's view of the grid is lost: its lines are not found"):
        watch.check(bare)
    with pytest.raises(RoomChangedError, match="view of the grid is lost"):
        watch.check(frames["nominal"])


def test_a_grid_seen_again_resets_the_count(scenes, ws):
    calibration, frames, _ = scenes
    watch = CameraPoseWatch(calibration, ws)
    bare = np.full_like(frames["nominal"], 100)
    for _ in range(3 * LOST_AFTER_VIEWS):
        watch.check(bare if _ % LOST_AFTER_VIEWS else frames["nominal"])


def test_the_arm_masked_out_is_not_taken_for_a_move(scenes, ws):
    calibration, frames, _ = scenes
    watch = CameraPoseWatch(calibration, ws)
    frame = frames["nominal"].copy()
    frame[200:300, 150:450] = (255, 255, 255)  # a bright bar (the arm) across the lines
    excluded = np.zeros(frame.shape[:2], bool)
    excluded[195:305, 145:455] = True
    assert watch.check(frame, excluded).correction is None

