"""The driver's perception on real MuJoCo renders: the robot's images with the camera's pose
watched (unmoved: exactly today's; moved: registered into the calibrated view, a calibration
made on the nominal sim before the move), the room's light followed (changed after
calibration, or during the run), and its puck measured at start-up
(``Perception.measure_puck``: a puck of another size than the workspace file's, in the sim's
world with that puck, the background retaken as the robot does)."""


import numpy as np
import pytest

from lfp_baxter.calibration.camera.camera_calibration import CameraCalibration
from lfp_baxter.calibration.camera.table_view import undistort
from lfp_baxter.calibration.perception.arm_removal import ArmRemover
from lfp_baxter.calibration.perception.robot_silhouette import RobotSilhouette
from lfp_baxter.core.errors import RoomChangedError
from lfp_baxter.core.grid import Cell
from lfp_baxter.calibration.perception.puck_size import MEASURED, PuckSizeError
from lfp_baxter.calibration.perception.scene_change import HAND_PUCKS
from lfp_baxter.drivers.grid_arm.perception import Perception
from lfp_baxter.drivers.hardware import CameraFrame
from lfp_baxter.drivers.registry import open_driver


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


# -- the room's light ------------------------------------------------------------------------
@pytest.fixture(scope="module")
def calibration(calibrated):
    """The nominal room's calibration folder and the empty scene as its robot images show it."""
    folder, _ = calibrated
    loaded = CameraCalibration.load(folder)
    return folder, undistort(loaded.info, loaded.background)


def _own_background(spec: str) -> np.ndarray:
    """The background a driver of ``spec`` measures when it calibrates in its own room."""
    with open_driver(spec) as driver:
        return driver.background().copy()


@pytest.mark.parametrize("light", [0.7, 1.25], ids=["faded to 70%", "a lamp on: 125%"])
def test_a_light_changed_after_calibration_is_followed(calibration, light):
    folder, nominal = calibration
    spec = f"sim+kinematic+perturb=light={light}"
    with open_driver(spec, calibration_dir=folder) as driver:
        for cell in (Cell(5, 4), Cell(0, 0), Cell(12, 8)):
            driver.reset_puck(cell)
            observation = driver.observe()
            np.testing.assert_allclose(observation.check.light, light, rtol=0.03)
            sighting = driver.perception.locate(observation.image)
            assert sighting.found and sighting.cell == cell, sighting.detail
        # the first view followed a step of the light: a correction of about its size
        assert driver.perception.room.version >= 1
        background = driver.background().astype(float)
    dimmed = _own_background(spec).astype(float)
    assert np.abs(background - dimmed).mean() < 2.0  # grey levels; the calibration's is far off
    assert np.abs(nominal - dimmed).mean() > 10.0


def test_the_first_view_after_a_step_reports_the_correction(calibration):
    folder, _ = calibration
    with open_driver("sim+kinematic+perturb=light=0.7", calibration_dir=folder) as driver:
        driver.reset_puck(Cell(3, 3))
        first = driver.observe().check
        (correction,) = first.corrections
        assert correction["kind"] == "light" and correction["size"] == pytest.approx(0.3, abs=0.03)
        again = driver.observe().check  # the same scene looked at again: corrected once, not twice
        assert again.corrections == () and again.light == first.light
        driver.reset_puck(Cell(4, 3))
        assert driver.observe().check.corrections == ()  # followed: nothing more to correct


def test_with_no_change_in_the_room_images_and_sightings_are_as_calibrated(calibration):
    folder, nominal = calibration
    with open_driver("sim", calibration_dir=folder) as driver:  # the arm in view, removed
        perception = driver.perception
        calibrated = undistort(perception.calibration.info, perception.calibration.background)
        for cell in (Cell(6, 4), Cell(10, 2)):
            driver.reset_puck(cell)
            frame = driver.hardware.camera_frame()
            image = perception.robot_image(frame, puck_cell=cell)
            # today's pipeline: the arm filled from the calibration's background, lens undone
            cal = perception.calibration
            silhouette = RobotSilhouette(cal.info, cal.pose, driver.workspace.table_top_corners())
            removed = ArmRemover(silhouette, cal.background)(frame.image, frame.joint_state).image
            assert np.array_equal(image, undistort(cal.info, removed))
            assert perception.last_check.light == (1.0, 1.0, 1.0)
            assert perception.locate(image).cell == cell
        assert perception.room.version == 0
        assert np.array_equal(driver.background(), calibrated) and np.array_equal(driver.background(), nominal)


def test_a_dark_object_passing_over_the_table_is_neither_absorbed_nor_taken_for_the_puck(calibration):
    folder, _ = calibration
    with open_driver("sim+kinematic+perturb=light=0.7", calibration_dir=folder) as driver:
        driver.reset_puck(Cell(2, 2))
        perception = driver.perception
        driver.observe()  # the step of the light followed
        version, background = perception.room.version, driver.background().copy()
        frame = driver.hardware.camera_frame()
        for step in range(6):  # a dark box (a sleeve, a tool) 90 x 70 px, crossing the table
            image = frame.image.copy()
            u = 330 + 40 * step
            image[200:270, u:u + 90] = (25, 22, 20)
            seen = perception.robot_image(CameraFrame(image, frame.stamp, frame.joint_state))
            sighting = perception.locate(seen)
            assert sighting.found and sighting.cell == Cell(2, 2), sighting.detail
        assert perception.room.version == version
        assert np.array_equal(driver.background(), background)
        # gone again: the puck alone, as before
        assert perception.locate(perception.robot_image(frame)).cell == Cell(2, 2)


@pytest.mark.parametrize("light, named", [(0.05, "too dark"), (3.0, "too bright")])
def test_a_table_too_dark_or_bright_to_measure_is_named(calibration, light, named):
    folder, _ = calibration
    with pytest.raises(RoomChangedError, match=named):  # at the first look: the start-up's
        with open_driver(f"sim+kinematic+perturb=light={light}", calibration_dir=folder) as driver:
            driver.observe()


# the sim's changes during a run, by its frames: each look locates the puck where it was put
CHANGES_OVER_TIME = {
    "light-ramp=0.7:12": 0.7,  # the light fading to 70 % over 12 frames, then held
    "light-step=1.25:4": 1.25,  # a lamp switched on at frame 4
    "flicker=0.15:6": None,  # mains flicker
    "shadow=0.25:12:10": None,  # a shadow (light x 0.75) passing over the table, after the start-up looks
    # a deeper one: its soft edge (~100 px) is sharper than the light field follows, and the
    # renderer's grid lines do not darken in proportion: a band along the edge differs by more
    # than the locator's contrast, and joins into a blob too large for a puck
    "shadow=0.4:12:10": pytest.mark.xfail(reason="a deep shadow's moving edge is not yet followed"),
    "object-drop=4": 1.0,  # a red block put down beside the grid, and left
}


@pytest.mark.parametrize("change", [pytest.param(c, marks=v) if isinstance(v, pytest.MarkDecorator) else c
                                    for c, v in CHANGES_OVER_TIME.items()], ids=str)
def test_the_sims_changes_during_a_run_are_followed(calibration, change):
    folder, _ = calibration
    cells = [Cell(1 + (i * 5) % 14, (i * 3) % 9) for i in range(16)]
    with open_driver(f"sim+kinematic+perturb={change}", calibration_dir=folder) as driver:
        for cell in cells:
            driver.reset_puck(cell)
            observation = driver.observe()
            sighting = driver.perception.locate(observation.image)
            assert sighting.found and sighting.cell == cell, (change, sighting.detail)
        light = CHANGES_OVER_TIME[change]
        if isinstance(light, float):
            np.testing.assert_allclose(observation.check.light, light, rtol=0.03)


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
