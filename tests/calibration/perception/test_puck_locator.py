"""The puck locator on the sim's real robot images (arm removal in the loop), against the true puck.

One kinematic sim driver serves the module; the puck is put down by hand (``move_puck_by_hand``)
and the arm is where the test says. Other pucks (size, shade) in other rooms are scenes built
directly (``bench.bench_puck_locator.PuckScene``), the locator told only the nominal puck. The
full sweeps and the cost per frame are in ``bench/bench_puck_locator.py``.
"""

import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from lfp_baxter.calibration.perception.puck_locator import SIGHTING_STATUSES, PuckLocator, PuckSighting
from lfp_baxter.calibration.camera.table_view import undistort
from lfp_baxter.core.grid import GRID, Cell

ROOT = Path(__file__).resolve().parents[3]


@pytest.fixture(scope="module")
def sim():
    from lfp_baxter.drivers.mujoco_sim import MujocoSimDriver, SimConfig

    with MujocoSimDriver(SimConfig(motion="kinematic")) as driver:
        yield driver


@pytest.fixture(scope="module")
def locator(sim):
    return PuckLocator(sim.calibration, sim.workspace)


def _sight(sim, locator, xy):
    sim.move_puck_by_hand(xy)
    image = sim.observe().image
    return locator.locate(image), image


def _error_mm(sim, sighting) -> float:
    return float(np.linalg.norm(sighting.position_xy - sim.puck_position()[:2]) * 1000)


def test_accuracy_over_cell_centres_and_off_centre_positions(sim, locator):
    sim.park_arm_clear()
    ws = sim.workspace
    rng = np.random.default_rng(13)
    cells = [Cell(int(x), int(y)) for x, y in zip(rng.integers(0, GRID.columns, 8), rng.integers(0, GRID.rows, 8))]
    cells += [Cell(0, 0), Cell(14, 8), Cell(0, 8), Cell(14, 0)]  # the corners: the most oblique view
    positions = [ws.cell_centre_xy(c) for c in cells]
    positions += [ws.cell_centre_xy(c) + rng.uniform(-0.015, 0.015, 2) for c in cells[:8]]
    errors = []
    for xy in positions:
        sighting, _ = _sight(sim, locator, xy)
        assert sighting.found, sighting.detail
        assert sighting.cell == ws.nearest_cell(sim.puck_position()[:2])[0], sighting.detail
        assert sighting.confidence > 0.85 and len(sighting.candidates) == 1
        errors.append(_error_mm(sim, sighting))
    assert np.median(errors) <= 2.0 and max(errors) <= 4.0, errors


def test_arm_retracted_beside_the_puck_is_removed_and_the_puck_found(sim, locator):
    # The arm where a pick-and-place leaves it (the retract pose for the cell), puck off-centre.
    ws = sim.workspace
    rng = np.random.default_rng(5)
    try:
        for cell in (Cell(2, 6), Cell(7, 4), Cell(13, 1)):
            sim.set_arm(sim.planner.retract_pose(cell))
            sim.move_puck_by_hand(ws.cell_centre_xy(cell) + rng.uniform(-0.015, 0.015, 2))
            observation = sim.observe()
            assert sim.perception.arm_remover.mask(observation.joint_state).sum() > 5000  # the arm is in view
            sighting = locator.locate(observation.image)
            assert sighting.found and sighting.cell == cell, sighting.detail
            assert _error_mm(sim, sighting) <= 4.0
    finally:
        sim.park_arm_clear()


def test_empty_table_is_none(sim, locator):
    sim.move_puck_by_hand([0.0, 3.0])  # far outside the camera's view
    sighting = locator.locate(sim.observe().image)
    assert sighting.status == "none" and not sighting.found
    assert sighting.position_xy is None and sighting.cell is None and sighting.candidates == ()
    assert sighting.confidence == 0.0 and "no dark blob" in sighting.detail
    # the calibration's own background, undistorted, is the same empty scene
    assert locator.locate(undistort(sim.calibration.info, sim.calibration.background)).status == "none"


def test_a_second_puck_like_disc_is_ambiguous(sim, locator):
    ws = sim.workspace
    true_xy = ws.cell_centre_xy(Cell(4, 3)) + [0.006, -0.004]
    sighting, image = _sight(sim, locator, true_xy)
    assert sighting.found
    # a second dark disc, a puck's size, drawn into the real frame two cells away
    other = ws.cell_centre_xy(Cell(6, 5))
    centre = locator._silhouette(other)[2]
    radius_px = sim.calibration.info.K[0, 0] * locator.radius / (sim.calibration.pose.position[2] - locator.top_z)
    colour = [int(v) for v in np.median(image[cv2.compare(cv2.cvtColor(image, cv2.COLOR_RGB2GRAY), 40, cv2.CMP_LT) > 0], axis=0)]
    doubled = cv2.circle(image.copy(), tuple(int(round(v)) for v in centre), int(round(radius_px)), colour, cv2.FILLED)
    two = locator.locate(doubled)
    assert two.status == "ambiguous" and not two.found
    assert two.position_xy is None and two.cell is None and len(two.candidates) == 2
    nearest = sorted(min(np.linalg.norm(c - xy) for c in two.candidates) for xy in (true_xy, other))
    assert nearest[1] < 0.004, two.candidates
    assert "2 puck-like blobs" in two.detail


def test_a_half_hidden_puck_is_none_not_a_biased_find(sim, locator):
    sighting, image = _sight(sim, locator, sim.workspace.cell_centre_xy(Cell(9, 2)))
    assert sighting.found
    # paint the puck's left half over with the background, as arm removal does where the arm covers
    centre = locator._silhouette(sighting.position_xy)[2]
    background = undistort(sim.calibration.info, sim.calibration.background)
    half = image.copy()
    u, v = int(round(centre[0])), int(round(centre[1]))
    half[v - 25 : v + 25, u - 25 : u] = background[v - 25 : v + 25, u - 25 : u]
    hidden = locator.locate(half)
    assert hidden.status == "none" and hidden.position_xy is None and hidden.candidates == ()
    assert 0.2 < hidden.confidence < locator.min_confidence
    assert "too small" in hidden.detail


@pytest.mark.parametrize("bad, problem", [
    (np.zeros((480, 640), np.uint8), r"got shape \(480, 640\)"),
    (np.zeros((240, 320, 3), np.uint8), r"got shape \(240, 320, 3\)"),
    (np.zeros((480, 640, 3), np.float32), "dtype float32"),
    ([[0, 0, 0]], "numpy array, got list"),
])
def test_a_wrong_image_is_refused_by_name(locator, bad, problem):
    with pytest.raises(ValueError, match=problem) as error:
        locator.locate(bad)
    assert "480 x 640 x 3 uint8" in str(error.value) or "numpy array" in str(error.value)


def test_sighting_as_dict_is_json_and_statuses_are_checked(sim, locator):
    sighting, _ = _sight(sim, locator, sim.workspace.cell_centre_xy(Cell(1, 1)))
    data = json.loads(json.dumps(sighting.as_dict()))
    assert data["status"] == "found" and data["cell"] == [1, 1]
    assert np.allclose(data["position_xy"], sighting.position_xy) and len(data["candidates"]) == 1
    assert abs(data["diameter_m"] - sim.workspace.puck_diameter) < 0.001 and data["diameter_m"] == sighting.diameter_m
    assert set(SIGHTING_STATUSES) == {"found", "none", "ambiguous"}
    with pytest.raises(ValueError, match="unknown sighting status"):
        PuckSighting("maybe", None, None, 0.0, (), "")
    with pytest.raises(ValueError, match="exactly when"):
        PuckSighting("none", np.zeros(2), Cell(0, 0), 0.0, (), "")


# Other pucks and rooms: (condition, diameter as a share of the nominal, grey shade or None: nominal black)
OTHER_PUCKS = [
    ("nominal", 0.8, None),
    ("nominal", 1.2, None),
    ("nominal", 1.0, 0.5),  # mid-grey: brighter than the brown table in every channel
    ("light 60%", 0.8, 0.5),
    ("light 150%", 1.2, 0.38),  # about the table's own brightness
    ("noise", 0.8, 0.38),  # the measured diameter reads ~3.5 % large: noise adds to the edge's contrast
]


@pytest.fixture(scope="module")
def spread(sim):
    from bench.bench_puck_locator import spread_positions

    return spread_positions(sim.workspace, 14, np.random.default_rng(3))


@pytest.mark.parametrize("condition, size, shade", OTHER_PUCKS)
def test_other_pucks_in_other_rooms_are_found_and_measured(sim, spread, condition, size, shade):
    from bench.bench_puck_locator import PuckScene

    ws = sim.workspace
    scene = PuckScene(sim.calibration, ws, size, shade, condition)
    locator = PuckLocator(scene.calibration, ws)  # told only the nominal puck
    errors, diameters = [], []
    for xy in spread:
        sighting = locator.locate(scene.image(xy))
        assert sighting.found, sighting.detail
        assert sighting.cell == ws.nearest_cell(xy)[0], sighting.detail
        assert sighting.confidence >= 0.85, sighting.detail
        errors.append(float(np.linalg.norm(sighting.position_xy - xy) * 1000))
        diameters.append(sighting.diameter_m)
    assert np.median(errors) <= 2.0 and max(errors) <= 4.0, errors
    # measured, not assumed: the median within 2 % of the true diameter (5 % in noise), every
    # one within 8 % (a grey puck across a white line's crossing loses a little of its edge there)
    share = np.array(diameters) / (size * ws.puck_diameter)
    assert abs(np.median(share) - 1.0) <= (0.05 if condition == "noise" else 0.02) and np.all(np.abs(share - 1.0) <= 0.08), np.round(share, 3)


@pytest.mark.parametrize("size", [0.8, 1.0])
def test_a_mid_grey_puck_on_a_grid_line_under_bright_light_is_found_whole(sim, size):
    # At 150 % light the white lines saturate, and where one runs under a mid-grey puck the
    # box-filtered line's edge mixes to the puck's own colour: the puck must not split in two.
    from bench.bench_puck_locator import PuckScene

    ws = sim.workspace
    scene = PuckScene(sim.calibration, ws, size, 0.5, "light 150%")
    locator = PuckLocator(scene.calibration, ws)
    # a line (at half a cell from the centre) 4-12 mm from the puck's centre; one puck by a crossing
    offsets = [(0.012, 0.0), (0.0, -0.016), (0.008, 0.0), (0.011, 0.011), (-0.014, 0.006)]
    for cell in (Cell(1, 1), Cell(7, 4), Cell(13, 7), Cell(3, 6)):
        for offset in offsets:
            xy = ws.cell_centre_xy(cell) + offset
            sighting = locator.locate(scene.image(xy))
            assert sighting.found and sighting.cell == cell, (cell, offset, sighting.detail)
            assert np.linalg.norm(sighting.position_xy - xy) * 1000 <= 1.0, (cell, offset, sighting.detail)
            assert abs(sighting.diameter_m / (size * ws.puck_diameter) - 1.0) <= 0.05, (cell, offset, sighting.detail)


def test_a_grey_puck_half_hidden_is_none_too(sim):
    from bench.bench_puck_locator import PuckScene

    ws = sim.workspace
    scene = PuckScene(sim.calibration, ws, 1.0, 0.5)
    locator = PuckLocator(scene.calibration, ws)
    xy = ws.cell_centre_xy(Cell(9, 2))
    image = scene.image(xy)
    assert locator.locate(image).found
    u, v = np.round(locator._silhouette(xy)[2]).astype(int)
    background = undistort(scene.calibration.info, scene.calibration.background)
    image[v - 25 : v + 25, u - 25 : u] = background[v - 25 : v + 25, u - 25 : u]
    hidden = locator.locate(image)
    assert hidden.status == "none" and hidden.position_xy is None and hidden.diameter_m is None, hidden.detail


def test_the_locator_loads_no_simulator():
    code = "import sys, lfp_baxter.calibration.perception.puck_locator; print(sorted(m for m in ('mujoco', 'torch') if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_a_noisy_camera_over_a_dark_table_sees_one_puck_not_noise(monkeypatch):
    # A dim room's camera: its noise alone exceeds the share of a dark table's brightness that
    # counts as a change, and the close joins noisy pixels into puck-sized blobs (a random room
    # of lfp collect --randomise-rooms gave three "pucks"). Each frame's noise is measured in its
    # difference from the background, and nothing below NOISE_MARGIN sigma counts.
    import lfp_baxter.calibration.perception.background_difference as background_difference
    from lfp_baxter.drivers.registry import open_driver

    with open_driver("sim+kinematic+perturb=table-rgb=0.3:0.27:0.23,noise=11") as driver:
        locator = PuckLocator(driver.calibration, driver.workspace)
        cells = (Cell(14, 7), Cell(2, 1), Cell(7, 4), Cell(11, 6))
        frames = []
        for cell in cells:
            driver.reset_puck(cell)
            frames.append(driver.observe().image)
        assert 11 <= locator.noise_sigma(frames[0]) <= 17  # the frame's and the background's noise
        for cell, image in zip(cells, frames):
            sighting = locator.locate(image)
            assert sighting.found and sighting.cell == cell, sighting.detail
        monkeypatch.setattr(background_difference, "NOISE_MARGIN", 0.0)  # the same locator without the floor
        assert not all(locator.locate(image).found for image in frames)
    clean = PuckLocator(driver.calibration, driver.workspace)
    assert clean.noise_floor(undistort(driver.calibration.info, driver.calibration.background)) == 0.0


def test_a_dimmed_room_is_seen_against_the_background_it_is_given(sim):
    """Today's background (the room as it is now, ``use_background``): the puck in a room at 70 %
    of the calibration's light is found against it; against the calibration's, the whole table differs."""
    locator = PuckLocator(sim.calibration, sim.workspace)
    sim.move_puck_by_hand(sim.workspace.cell_centre_xy(Cell(5, 4)))
    dimmed = np.rint(sim.observe().image * 0.7).astype(np.uint8)
    assert not locator.locate(dimmed).found
    empty = undistort(sim.calibration.info, sim.calibration.background)
    locator.use_background(np.rint(empty * 0.7).astype(np.uint8))
    sighting = locator.locate(dimmed)
    assert sighting.found and sighting.cell == Cell(5, 4)
    with pytest.raises(ValueError, match="background"):
        locator.use_background(empty[:100])


# -- the puck the robot measured (calibration/perception/puck_size.py) ---------------------------

@pytest.mark.parametrize("share", [0.5, 0.75, 1.5, 2.0])
def test_a_puck_of_another_size_is_surveyed_then_gated_against_its_measured_size(sim, share):
    from bench.bench_puck_locator import PuckScene
    from lfp_baxter.calibration.perception.puck_size import measured_puck

    ws = sim.workspace
    scene = PuckScene(sim.calibration, ws, share)
    locator = PuckLocator(scene.calibration, ws)  # told the nominal puck: refuses this one
    xy = ws.cell_centre_xy(Cell(3, 6))
    image = scene.image(xy)
    refused = locator.locate(image)
    assert refused.status == "none" and ("too small" if share < 1 else "too large") in refused.detail, refused.detail
    surveyed = locator.survey(image)
    assert surveyed.found and surveyed.cell == Cell(3, 6) and surveyed.confidence >= 0.9, surveyed.detail
    size = measured_puck([surveyed, locator.survey(image)], ws.puck_diameter)
    assert abs(size.diameter_m / (share * ws.puck_diameter) - 1.0) <= 0.03, size
    locator.use_puck_size(size)
    assert locator.radius == size.diameter_m / 2 and locator.puck_size is size
    for cell in (Cell(0, 0), Cell(14, 8), Cell(9, 2), Cell(12, 1)):  # corners: the most oblique views
        xy = ws.cell_centre_xy(cell) + [0.004, -0.006]
        sighting = locator.locate(scene.image(xy))
        assert sighting.found and sighting.cell == cell, sighting.detail
        assert np.linalg.norm(sighting.position_xy - xy) * 1000 <= 1.0 and sighting.confidence >= 0.85, sighting.detail
        assert "of the measured" in sighting.detail
    # half of the measured puck hidden, as arm removal paints it: too small for it, as for the nominal one
    xy = ws.cell_centre_xy(Cell(9, 2))
    image = scene.image(xy)
    u, v = np.round(locator._silhouette(xy)[2]).astype(int)
    r = int(np.ceil(40 * share))
    image[v - r : v + r, u - r : u] = undistort(scene.calibration.info, scene.calibration.background)[v - r : v + r, u - r : u]
    assert locator.locate(image).status == "none"


def test_the_survey_takes_no_part_of_a_puck_for_a_small_whole_one(sim, locator):
    sighting, image = _sight(sim, locator, sim.workspace.cell_centre_xy(Cell(9, 2)))
    u, v = np.round(locator._silhouette(sighting.position_xy)[2]).astype(int)
    image[v - 25 : v + 25, u - 25 : u] = undistort(sim.calibration.info, sim.calibration.background)[v - 25 : v + 25, u - 25 : u]
    surveyed = locator.survey(image)  # half a puck: in the survey's size range, not its shape
    assert not surveyed.found and surveyed.confidence < 0.8, surveyed.detail


def test_the_nominal_puck_measured_gives_the_sightings_of_today(sim):
    from lfp_baxter.calibration.perception.puck_size import measured_puck

    today, measured = PuckLocator(sim.calibration, sim.workspace), PuckLocator(sim.calibration, sim.workspace)
    sim.park_arm_clear()
    sim.move_puck_by_hand(sim.workspace.cell_centre_xy(Cell(5, 5)))
    image = sim.observe().image
    size = measured_puck([measured.survey(image)] * 2, sim.workspace.puck_diameter)
    measured.use_puck_size(size)
    assert size.is_nominal and size.measured_m != size.diameter_m
    for xy in ([0.52, -0.17], [0.77, -0.41], [0.481, 0.021], [0.0, 3.0]):
        sim.move_puck_by_hand(xy)
        image = sim.observe().image
        assert measured.locate(image).as_dict() == today.locate(image).as_dict()
    with pytest.raises(TypeError, match="PuckSize"):
        measured.use_puck_size(0.03)
