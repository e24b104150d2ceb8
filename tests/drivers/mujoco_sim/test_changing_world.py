"""drivers/mujoco_sim/changing_world.py, through the sim hardware's camera_frame() (real MuJoCo
renders): each change over time changes the frames by as much as it says, at the frame it says
and not before; an unchanged room's frames are served again as before; the robot keeps its
calibration."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from lfp_baxter.calibration.perception.puck_size import SURVEY_SIGHTINGS
from lfp_baxter.core.errors import DriverError
from lfp_baxter.core.grid import Cell
from lfp_baxter.drivers.mujoco_sim import physics
from lfp_baxter.drivers.mujoco_sim.changing_world import SHADOW_WIDTH_SHARE
from lfp_baxter.drivers.mujoco_sim.driver import SimConfig, sim_hardware
from lfp_baxter.drivers.mujoco_sim.perturbations import KNOCK_IMAGE_DIRECTION, get_perturbation
from lfp_baxter.drivers.mujoco_sim.scene_edits import DROPPED_OBJECT_HALF_M, dropped_object_xy
from lfp_baxter.drivers.registry import open_driver
from lfp_baxter.robots.workspace import CameraConfig, load_workspace

NOMINAL = load_workspace()
TABLE_PATCH = (slice(20, 60), slice(20, 80))  # table, off the grid and the dropped object


def frames(text: str | None, count: int) -> tuple[list[np.ndarray], list[dict], object]:
    """``count`` frames of a sim in the room ``text`` makes (robot hidden, nothing moving), the
    changes' state after each, and the hardware (closed)."""
    perturbation = get_perturbation(text) if text else None
    hardware = sim_hardware(SimConfig(robot_images="hidden", start_cell=Cell(7, 4)), NOMINAL, perturbation)
    hardware.open()
    try:
        images, states = [], []
        for _ in range(count):
            images.append(hardware.camera_frame().image.astype(np.float64))
            states.append(hardware.world_change_state())
        return images, states, hardware
    finally:
        hardware.close()


def table_mean(image) -> float:
    return float(image[TABLE_PATCH].mean())


def shift(before, after) -> np.ndarray:
    """How far ``after`` is moved against ``before`` (pixels, u right, v down): phase correlation."""
    (du, dv), _ = cv2.phaseCorrelate(before.mean(axis=2), after.mean(axis=2), cv2.createHanningWindow((640, 480), cv2.CV_64F))
    return np.array([du, dv])


@pytest.fixture(scope="module")
def nominal():
    return frames(None, 1)[0][0]


def test_a_light_ramp_darkens_each_frame_as_specified_then_holds_as_the_static_light(nominal):
    images, states, _ = frames("light-ramp=0.4:4", 7)
    for n, image in enumerate(images):
        factor = 1 + (0.4 - 1) * min(n / 4, 1)
        assert states[n]["light_factor"] == pytest.approx(factor)
        assert table_mean(image) == pytest.approx(factor * table_mean(nominal), rel=0.02), n
    assert np.array_equal(images[4], images[6])  # held
    static = frames("light=0.4", 1)[0][0]
    assert np.abs(images[6] - static).max() <= 1  # the same as the static light at F


def test_a_light_step_changes_at_its_frame_and_not_before(nominal):
    images, _, _ = frames("light-step=1.5:3", 5)
    assert all(np.array_equal(image, nominal) for image in images[:3])
    assert table_mean(images[3]) == pytest.approx(1.5 * table_mean(nominal), rel=0.02)
    assert np.array_equal(images[3], images[4])


def test_flicker_follows_its_sine(nominal):
    images, _, _ = frames("flicker=0.2:4", 5)
    ratios = [table_mean(image) / table_mean(nominal) for image in images]
    assert ratios == pytest.approx([1.0, 1.2, 1.0, 0.8, 1.0], abs=0.02)


@pytest.mark.parametrize("pixels", [2, 8])
def test_a_knock_moves_the_grids_image_by_its_pixels_at_its_frame(pixels):
    images, states, _ = frames(f"camera-knock={pixels}:0:2", 4)
    assert np.array_equal(images[0], images[1]) and np.array_equal(images[2], images[3])
    assert np.allclose(shift(images[0], images[1]), 0, atol=0.05)
    moved = shift(images[1], images[2])
    np.testing.assert_allclose(moved, pixels * np.array(KNOCK_IMAGE_DIRECTION), atol=0.1 * pixels + 0.1)
    assert states[1]["camera_moved_m"] == 0 and states[2]["camera_moved_m"] > 0
    assert states[2]["camera_turned_deg"] == pytest.approx(0, abs=1e-4)


def test_a_knocks_tilt_turns_the_camera_about_the_tilt_axis():
    perturbation = get_perturbation("camera-knock=0:1:1")
    hardware = sim_hardware(SimConfig(robot_images="hidden"), NOMINAL, perturbation)
    hardware.open()
    try:
        before = hardware.camera_frame().image.astype(np.float64)
        after = hardware.camera_frame().image.astype(np.float64)
        state = hardware.world_change_state()
        cam = hardware.scene.camera
        xmat = hardware.data.cam_xmat[cam].reshape(3, 3)
        turned = CameraConfig(640, 480, NOMINAL.camera.fovy_deg, hardware.data.cam_xpos[cam].copy(),
                              np.concatenate([xmat[:, 0], xmat[:, 1]]))
    finally:
        hardware.close()
    assert state["camera_turned_deg"] == pytest.approx(1.0, abs=1e-3) and state["camera_moved_m"] < 1e-9
    centre = [*NOMINAL.grid_centre_xy, NOMINAL.table_top_z]
    expected = turned.project([centre])[0] - NOMINAL.camera.project([centre])[0]
    assert np.linalg.norm(expected) > 10  # 1 degree at 1.4 m: tens of pixels
    np.testing.assert_allclose(shift(before, after), expected, atol=1.0)


def test_a_shadow_darkens_a_band_moving_across_the_table_then_is_gone(nominal):
    depth = 0.5
    images, states, _ = frames(f"shadow={depth}:1:4", 7)
    assert np.array_equal(images[0], nominal) and np.abs(images[5] - nominal).max() <= 1
    assert [s["shadows"] for s in states][5] == []
    rows = slice(100, 380)
    centres = []
    for image in images[2:5]:  # a quarter, half and three quarters of the way
        ratio = (image[rows] + 1).mean(axis=(0, 2)) / (nominal[rows] + 1).mean(axis=(0, 2))  # per column
        dark = ratio < 1 - depth / 2  # half dark or more
        assert ratio.min() == pytest.approx(1 - depth, abs=0.03) and ratio.max() < 1.01
        centres.append(np.flatnonzero(dark).mean())
    assert centres[0] < centres[1] < centres[2] and centres[1] == pytest.approx(320, abs=40)  # left to right
    # Half way, wholly in view: about a third of the table wide (the table's width along base y).
    ratio = (images[3][rows] + 1).mean(axis=(0, 2)) / (nominal[rows] + 1).mean(axis=(0, 2))
    width_m = np.count_nonzero(ratio < 1 - depth / 2) / NOMINAL.camera.focal_px \
        * (NOMINAL.camera.position[2] - NOMINAL.table_top_z)
    assert width_m == pytest.approx(SHADOW_WIDTH_SHARE * NOMINAL.table_size_xy[1], rel=0.1)


def test_the_object_appears_at_its_frame_beside_the_grid(nominal):
    images, states, _ = frames("object-drop=2", 4)
    def red(image):
        return (image[..., 0] > 150) & (image[..., 1] < 90) & (image[..., 2] < 80)
    assert not any(red(image).any() for image in images[:2]) and np.array_equal(images[1], nominal)
    assert not states[1]["object_dropped"] and states[2]["object_dropped"]
    blob = red(images[2])
    area_m2 = 4 * DROPPED_OBJECT_HALF_M[0] * DROPPED_OBJECT_HALF_M[1]
    px_per_m = NOMINAL.camera.focal_px / (NOMINAL.camera.position[2] - NOMINAL.table_top_z)
    assert np.count_nonzero(blob) == pytest.approx(area_m2 * px_per_m**2, rel=0.25)  # its top, about
    v, u = np.nonzero(blob)
    centre = NOMINAL.camera.project([[*dropped_object_xy(NOMINAL), NOMINAL.table_top_z]])[0]
    assert np.hypot(u.mean() - centre[0], v.mean() - centre[1]) < 8
    grid = NOMINAL.grid_image_corners()
    assert u.max() < grid[:, 0].min() - 5  # beside the grid, on no cell
    assert np.array_equal(images[2], images[3])


def test_changes_combine_with_static_kinds(nominal):
    images, states, _ = frames("light=0.5,light-step=2:1,noise=3", 2)
    clean = frames("light=0.5", 1)[0][0]
    assert np.std(images[0] - clean) == pytest.approx(3, rel=0.2)  # the noise, on the dimmed frame
    assert table_mean(images[1]) == pytest.approx(table_mean(nominal), rel=0.02)  # 0.5 x 2
    assert states[1]["light_factor"] == 2.0


def test_a_moment_in_seconds_counts_simulated_time_from_the_first_frame(nominal):
    perturbation = get_perturbation("light-step=0.5:0.3s")
    hardware = sim_hardware(SimConfig(robot_images="hidden"), NOMINAL, perturbation)
    hardware.open()
    try:
        with hardware.lock:
            physics.step_for(hardware.scene, hardware.data, 0.5)  # before the first frame: not counted
        seen = [hardware.camera_frame().image.astype(np.float64)]
        with hardware.lock:
            physics.step_for(hardware.scene, hardware.data, 0.2)
        seen.append(hardware.camera_frame().image.astype(np.float64))
        with hardware.lock:
            physics.step_for(hardware.scene, hardware.data, 0.15)
        seen.append(hardware.camera_frame().image.astype(np.float64))
        state = hardware.world_change_state()
    finally:
        hardware.close()
    assert table_mean(seen[0]) == pytest.approx(table_mean(seen[1]), abs=0.5)
    assert table_mean(seen[2]) == pytest.approx(0.5 * table_mean(seen[0]), rel=0.02)
    assert state["frames"] == 3 and state["seconds"] == pytest.approx(0.35, abs=0.01)


def test_with_no_change_active_the_frames_are_as_before_and_served_again(nominal):
    for text in (None, "light-step=2:1000", "object-drop=1000", "camera-knock=3:1:1000"):
        perturbation = get_perturbation(text) if text else None
        hardware = sim_hardware(SimConfig(robot_images="hidden", start_cell=Cell(7, 4)), NOMINAL, perturbation)
        hardware.open()
        try:
            first, second = hardware.camera_frame(), hardware.camera_frame()
            assert second is first, text  # the cached frame: no render
            assert np.array_equal(first.image, nominal), text
            assert hardware.world_change_state()["frames"] == 2
        finally:
            hardware.close()


def test_the_state_of_an_unopened_sim_is_refused():
    hardware = sim_hardware(SimConfig(), NOMINAL, get_perturbation("light-step=2:1"))
    with pytest.raises(DriverError, match="the simulation is not open"):
        hardware.world_change_state()


def test_the_robot_keeps_its_calibration_and_only_its_frames_count():
    with open_driver("sim+kinematic+perturb=camera-knock=0:2:0") as driver:
        # calibrating took none; measuring the puck took its looks (calibration/perception/puck_size.py),
        # once: the camera's watch followed the knock in the first of them
        start_up = driver.hardware.world_change_state()["frames"]
        assert start_up == SURVEY_SIGHTINGS
        np.testing.assert_allclose(driver.calibration.pose.position, NOMINAL.camera.position, atol=0.003)
        driver.observe()
        state = driver.hardware.world_change_state()
        assert state["frames"] == start_up + 1 and state["camera_turned_deg"] == pytest.approx(2.0, abs=1e-3)
        assert driver.perturbation.summary()["changes_over_time"] == ["camera-knock=0:2:0"]
