"""The driver's perception on real MuJoCo renders: the robot's images with the camera's pose
watched (unmoved: exactly today's; moved: registered into the calibrated view, a calibration
made on the nominal sim before the move), and its puck measured at start-up
(``Perception.measure_puck``: a puck of another size than the workspace file's, in the sim's
world with that puck, the background retaken as the robot does)."""

import numpy as np
import pytest

from lfp_baxter.calibration.camera.table_view import undistort
from lfp_baxter.calibration.perception.arm_removal import ArmRemover
from lfp_baxter.calibration.perception.robot_silhouette import RobotSilhouette
from lfp_baxter.core.grid import Cell
from lfp_baxter.drivers.registry import open_driver
from lfp_baxter.calibration.perception.puck_size import MEASURED, PuckSizeError
from lfp_baxter.calibration.perception.scene_change import HAND_PUCKS
from lfp_baxter.drivers.grid_arm.perception import Perception


@pytest.fixture(scope="module")
def calibrated(tmp_path_factory):
    folder = tmp_path_factory.mktemp("cal")
    with open_driver("sim+kinematic") as driver:
        driver.calibration.save(folder)
        driver.reset_puck(Cell(4, 3))
        unmoved = driver.observe().image
    return folder, unmoved


def _grid_region(ws, calibration):
    corners = calibration.grid_corners_px(ws)
    (u0, v0), (u1, v1) = np.floor(corners.min(axis=0)).astype(int), np.ceil(corners.max(axis=0)).astype(int)
    return np.s_[v0 : v1 + 1, u0 : u1 + 1]


def test_an_unmoved_camera_s_images_are_exactly_today_s_with_the_arm_in_view(calibrated):
    folder, _ = calibrated
    with open_driver("sim", calibration_dir=folder) as driver:
        driver.reset_puck(Cell(4, 3))
        driver.perform("right")  # the arm in view at its retract point
        perception, cal = driver.perception, driver.calibration
        frame = driver.hardware.camera_frame()
        silhouette = RobotSilhouette(cal.info, cal.pose, driver.workspace.table_top_corners())
        today = undistort(cal.info, ArmRemover(silhouette, cal.background)(frame.image, frame.joint_state).image)
        np.testing.assert_array_equal(perception.robot_image(frame, puck_cell=Cell(5, 3)), today)
        check = perception.last_check
        assert check.camera_residual_px < 0.5 and check.corrections == ()
        assert not perception.camera_watch.moved and perception.camera is cal


@pytest.mark.parametrize("move", ["camera-shift=0.003", "camera-tilt=1.5"])
def test_a_moved_camera_is_followed_and_its_images_stay_in_the_calibrated_view(calibrated, ws, move):
    folder, unmoved = calibrated
    with open_driver(f"sim+kinematic+perturb={move}", calibration_dir=folder) as driver:
        driver.reset_puck(Cell(4, 3))
        observation = driver.observe()
        perception = driver.perception
        (correction,) = observation.check.corrections
        assert correction["kind"] == "camera-pose" and observation.check.camera_residual_px < 1.0
        assert perception.camera.pose is perception.camera_watch.pose is not driver.calibration.pose
        region = _grid_region(ws, driver.calibration)
        moved_raw = undistort(driver.calibration.info, driver.hardware.camera_frame().image)
        registered = np.abs(observation.image[region].astype(int) - unmoved[region]).mean()
        unregistered = np.abs(moved_raw[region].astype(int) - unmoved[region]).mean()
        assert registered < 0.2 * unregistered and registered < 1.0, (registered, unregistered)
        for cell in (Cell(4, 3), Cell(0, 0), Cell(14, 8), Cell(10, 6)):
            driver.reset_puck(cell)
            sighting = driver.locate_puck()
            assert sighting.found and sighting.cell == cell, sighting.detail
        assert driver.observe().check.corrections == ()  # said once, in the view that corrected it


@pytest.fixture(scope="module")
def sim():
    from lfp_baxter.drivers.mujoco_sim import MujocoSimDriver, SimConfig

    with MujocoSimDriver(SimConfig(motion="kinematic")) as driver:
        yield driver


def _half_hidden(scene, perception, xy, share):
    """The puck's left half painted over with the background, as arm removal paints the arm."""
    image = scene.image(xy)
    u, v = np.round(perception.locator._silhouette(xy, share * perception.locator.nominal_radius)[2]).astype(int)
    r = int(np.ceil(40 * share))
    background = undistort(scene.calibration.info, scene.calibration.background)
    image[v - r : v + r, u - r : u] = background[v - r : v + r, u - r : u]
    return image


@pytest.mark.parametrize("share", [0.75, 1.5])
def test_a_puck_partly_hidden_at_start_up_is_measured_once_the_view_is_clear(sim, share):
    from bench.bench_puck_locator import PuckScene

    ws = sim.workspace
    scene = PuckScene(sim.calibration, ws, share)
    perception = Perception(scene.calibration, ws, remove_arm=False)
    xy = ws.cell_centre_xy(Cell(0, 0))
    views = {"hidden": _half_hidden(scene, perception, xy, share), "clear": scene.image(xy)}
    state = {"view": "hidden", "cleared": 0}

    def clear_view():
        state["view"], state["cleared"] = "clear", state["cleared"] + 1

    with pytest.raises(PuckSizeError, match="no puck to measure"):  # no clear_view: nothing changes
        perception.measure_puck(lambda: views[state["view"]])
    assert perception.puck_size.is_nominal and perception.locator.radius == perception.locator.nominal_radius
    size = perception.measure_puck(lambda: views[state["view"]], clear_view)
    assert state["cleared"] == 1 and size.source == MEASURED and perception.puck_size is size
    assert abs(size.diameter_m / (share * ws.puck_diameter) - 1.0) <= 0.03, size
    # from now on the locator and the visibility check both know this puck
    assert perception.locator.puck_size is size and perception.visibility.puck_size is size
    sighting = perception.locate(scene.image(ws.cell_centre_xy(Cell(6, 3))))
    assert sighting.found and sighting.cell == Cell(6, 3), sighting.detail
    assert "puck_diameter_mm" in perception.cache_key()
    # a hand changes more than three pucks' areas: the measured puck's when larger, so that it
    # alone is no hand; the file's when smaller, so that the watch is no more jumpy than today
    larger = max(share, 1.0) ** 2 * perception.locator.nominal_puck_px
    assert abs(perception.scene_change.hand_min_px / (HAND_PUCKS * larger) - 1.0) < 0.1


def test_a_puck_hidden_even_with_the_view_clear_is_an_error_naming_what_was_seen(sim):
    from bench.bench_puck_locator import PuckScene

    ws = sim.workspace
    scene = PuckScene(sim.calibration, ws, 1.0)
    perception = Perception(scene.calibration, ws, remove_arm=False)
    hidden = _half_hidden(scene, perception, ws.cell_centre_xy(Cell(4, 4)), 1.0)
    with pytest.raises(PuckSizeError, match=r"no puck to measure .*IoU 0\.[4-7]"):
        perception.measure_puck(lambda: hidden, lambda: None)
    assert perception.puck_size.source != MEASURED


def test_a_size_that_cannot_be_trusted_keeps_the_files_puck_when_the_usual_gate_sees_it(sim):
    from bench.bench_puck_locator import PuckScene

    ws = sim.workspace
    xy = ws.cell_centre_xy(Cell(5, 2))
    nominal, larger = PuckScene(sim.calibration, ws, 1.0), PuckScene(sim.calibration, ws, 1.06)
    perception = Perception(nominal.calibration, ws, remove_arm=False)
    looks = iter([nominal.image(xy), larger.image(xy)] * 3)  # two looks that disagree on the size, each time
    size = perception.measure_puck(lambda: next(looks), lambda: None)
    assert size.is_nominal and size.measured_m is None and perception.puck_size is size
    assert size.source.startswith("the workspace file's (not measured): the puck's size changed between 2 looks")
