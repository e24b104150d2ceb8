"""The grid's lines' residual against a camera pose, on real MuJoCo renders of an unmoved and a moved camera."""

import time

import numpy as np
import pytest

from lfp_baxter.calibration.camera.grid_residual import MIN_SAMPLES, GridLineSampler
from lfp_baxter.core.grid import Cell
from lfp_baxter.drivers.registry import open_driver


def _frame(spec, calibration_dir=None, cell=Cell(3, 2)):
    with open_driver(spec, calibration_dir=calibration_dir) as driver:
        driver.reset_puck(cell)
        return driver.hardware.camera_frame().image, driver.calibration


@pytest.fixture(scope="module")
def scenes(tmp_path_factory):
    """The calibration made on the nominal sim, and frames of its camera unmoved and shifted."""
    folder = tmp_path_factory.mktemp("cal")
    nominal, calibration = _frame("sim+kinematic")
    calibration.save(folder)
    frames = {"nominal": nominal}
    for shift in (0.002, 0.004, 0.008):
        frames[shift] = _frame(f"sim+kinematic+perturb=camera-shift={shift}", folder)[0]
    return calibration, frames


@pytest.fixture(scope="module")
def sampler(scenes, ws):
    calibration, _ = scenes
    return GridLineSampler(calibration.info, calibration.pose, ws, calibration.background)


def test_the_unmoved_camera_s_lines_lie_where_its_pose_puts_them(sampler, scenes):
    check = sampler.measure(scenes[1]["nominal"])
    assert check.residual_px < 0.5
    assert check.found_share > 0.95 and min(check.measured) > 100


def test_the_residual_grows_with_the_camera_s_move(sampler, scenes):
    frames = scenes[1]
    residuals = [sampler.measure(frames[shift]).residual_px for shift in (0.002, 0.004, 0.008)]
    nominal = sampler.measure(frames["nominal"]).residual_px
    assert nominal < residuals[0] < residuals[1] < residuals[2], (nominal, residuals)
    assert residuals[1] > 2.0  # a 4 mm move is a few pixels


def test_noise_leaves_the_residual_as_it_is(sampler, scenes):
    rng = np.random.default_rng(0)
    frame = scenes[1]["nominal"]
    noisy = np.clip(frame + rng.normal(0, 8, frame.shape), 0, 255).astype(np.uint8)
    assert abs(sampler.measure(noisy).residual_px - sampler.measure(frame).residual_px) < 0.1


def test_excluded_pixels_and_what_lies_on_the_table_are_left_out(sampler, scenes):
    frame = scenes[1][0.004]
    everything = sampler.measure(frame)
    excluded = np.zeros(frame.shape[:2], bool)
    excluded[:, :320] = True  # the left half hidden: the other half still measures the move
    half = sampler.measure(frame, excluded)
    assert sum(half.measured) < 0.6 * sum(everything.measured)
    assert half.residual_px == pytest.approx(everything.residual_px, abs=0.5)
    covered = frame.copy()
    covered[:, :320] = (60, 120, 200)  # a blue sleeve over half the table: hidden, not "paint lost"
    sleeve = sampler.measure(covered)
    assert sleeve.unhidden < 0.6 * everything.unhidden and sleeve.found_share > 0.9
    hidden = sampler.measure(frame, np.ones(frame.shape[:2], bool))
    assert hidden.residual_px is None and max(hidden.measured) < MIN_SAMPLES  # nothing left: no residual


def test_bad_input_is_refused_naming_it(sampler, scenes):
    frame = scenes[1]["nominal"]
    with pytest.raises(ValueError, match="480 x 640 x 3 uint8 camera frame"):
        sampler.measure(frame[:100])
    with pytest.raises(ValueError, match="excluded mask must be 480 x 640"):
        sampler.measure(frame, np.zeros((10, 10), bool))


def test_a_view_s_check_costs_well_under_a_millisecond(sampler, scenes):
    frame, excluded = scenes[1]["nominal"], np.zeros((480, 640), bool)
    costs = []
    for _ in range(30):
        start = time.perf_counter()
        sampler.measure(frame, excluded)
        costs.append(time.perf_counter() - start)
    assert min(costs) < 1e-3, min(costs)  # the fastest: what it costs on an unloaded machine


def test_a_grid_moved_by_a_whole_cell_shows_paint_past_its_outer_lines(sampler, scenes, ws):
    frame = scenes[1]["nominal"]
    assert sampler.measure(frame).paint_beyond_share == 0.0
    cell_px = np.linalg.norm(np.diff(ws.grid_image_corners()[:2], axis=0)) / ws.grid.columns
    moved = np.roll(frame, int(round(cell_px)), axis=1)  # every line on the next one's place
    check = sampler.measure(moved)
    assert check.residual_px < 1.0  # the lines' residual alone cannot tell
    assert check.paint_beyond_share > 0.15


def test_the_puck_s_cell_is_left_out(sampler, scenes):
    frame = scenes[1]["nominal"]  # the puck in (3, 2)
    near = sampler.near_cell(Cell(10, 6))
    assert 2 <= near.sum() <= 12  # the four lines round the cell, and those the grown cell touches
    everything, without = sampler.measure(frame), sampler.measure(frame, left_out=near)
    assert sum(without.measured) == sum(everything.measured) - near.sum()
    assert without.unhidden == everything.unhidden - near.sum()
    assert not sampler.near_cell(Cell(3, 2))[near].any()  # another cell, other samples
