"""drivers/mujoco_sim/perturbations.py: each named change of the simulated world changes what the
camera sees as it should, and the robot's side is never told (camera-moved: recalibrated from
the image, the true pose unread; puck size: the locator keeps the nominal one); the parametric
ones change it by as much as their value says, and combinations apply all their parts."""

from __future__ import annotations

import json

import mujoco
import numpy as np
import pytest

from lfp_baxter.drivers.mujoco_sim.camera import SimCamera, View
from lfp_baxter.drivers.mujoco_sim.perturbations import (
    CAMERA_SHIFT_M, CAMERA_TILT_AXIS, CAMERA_TILT_DEG, DISTRACTOR_CELL, KINDS, NOISE_SIGMA, PERTURBATIONS,
    SLEEVE_RGBA, get_perturbation,
)
from lfp_baxter.drivers.registry import open_driver
from lfp_baxter.core.grid import Cell
from lfp_baxter.robots.human_arm import human_arm_pose
from lfp_baxter.robots.scene import build_scene
from lfp_baxter.robots.workspace import load_workspace

PUCK_CELL = Cell(3, 2)
NOMINAL = load_workspace()


_SCENES = {}


def render(name: str | None, puck: Cell = PUCK_CELL, human: bool = False, frames: int = 1):
    """What the camera sees (robot hidden) in the world ``name`` makes, the puck in ``puck``."""
    p = get_perturbation(name) if name else None
    world = p.world_workspace(NOMINAL) if p else NOMINAL
    builds = name if p is not None and (p.world or p.spec) else None  # a frame effect: the nominal scene
    if builds not in _SCENES:
        _SCENES[builds] = build_scene(world, edit=p.spec if p else None)
    scene = _SCENES[builds]
    data = mujoco.MjData(scene.model)
    data.qpos[scene.puck_qpos_adr: scene.puck_qpos_adr + 3] = world.puck_rest_position(puck)
    data.qpos[scene.puck_qpos_adr + 3: scene.puck_qpos_adr + 7] = [1, 0, 0, 0]
    for mocap in scene.human_mocap.values():
        data.mocap_pos[mocap] = [2.0, 0.0, -0.5]
    if human:
        h = world.human
        for pose in human_arm_pose(h["shoulder_m"], world.puck_rest_position(puck), world.puck_diameter / 2,
                                   world.puck_height, h["upper_arm_m"], h["forearm_m"], h["hand_m"]):
            data.mocap_pos[scene.human_mocap[pose.name]] = pose.centre
            data.mocap_quat[scene.human_mocap[pose.name]] = pose.quat
    mujoco.mj_forward(scene.model, data)
    camera = SimCamera(scene, frame_effect=p.frame_effect() if p else None)
    try:
        images = [camera.render(data, View.WITHOUT_ROBOT).astype(float) for _ in range(frames)]
    finally:
        camera.close()
    return images[0] if frames == 1 else images


@pytest.fixture(scope="module")
def nominal():
    return render(None)


def cell_box(cell: Cell, half: float = 0.5):
    """Pixel rows and columns around ``cell``'s centre (the nominal camera)."""
    corners = [NOMINAL.cell_centre_xy(cell) + d * NOMINAL.cell_size * half for d in (np.array([-1, -1]), np.array([1, 1]))]
    uv = NOMINAL.camera.project([[*c, NOMINAL.table_top_z] for c in corners])
    (u0, u1), (v0, v1) = np.sort(uv[:, 0]).astype(int), np.sort(uv[:, 1]).astype(int)
    return slice(v0, v1), slice(u0, u1)


def dark_pixels(image) -> int:
    return int(np.count_nonzero(image.max(axis=2) < 50))


TABLE_PATCH = (slice(20, 60), slice(20, 80))  # table, off the grid


def test_unknown_names_are_refused_naming_the_known_ones():
    with pytest.raises(ValueError, match="unknown perturbation 'foggy'; known: light-dim, .*camera-moved"):
        get_perturbation("foggy")
    with pytest.raises(ValueError, match="unknown perturbation 'foggy'"):
        open_driver("sim+perturb=foggy")
    with pytest.raises(ValueError, match="at most one perturb"):
        open_driver("sim+perturb=noise+perturb=blur")


def test_the_suite_holds_the_fourteen_scene_changes_and_moves_the_camera_at_most_3_cm_and_3_degrees():
    assert {"light-dim", "light-bright", "light-side", "second-light", "table-colour", "table-texture",
            "puck-shade", "puck-small", "puck-large", "distractor", "noise", "blur", "sleeve-colour",
            "camera-moved"} <= set(PERTURBATIONS)
    assert get_perturbation("camera-moved").recalibrate and get_perturbation("sleeve-colour").demonstrations
    assert np.linalg.norm(CAMERA_SHIFT_M) <= 0.03 and CAMERA_TILT_DEG <= 3.0


def test_lights(nominal):
    assert render("light-dim").mean() < 0.75 * nominal.mean()
    assert render("light-bright").mean() > 1.15 * nominal.mean()
    # From the robot's left (base +y, the image's left): the table's left side lit more than its right.
    side = render("light-side")
    def left_minus_right(image):
        return image[150:330, 20:80].mean() - image[150:330, 560:620].mean()
    assert left_minus_right(side) > left_minus_right(nominal) + 3 and side.mean() < 0.95 * nominal.mean()
    second = render("second-light")  # the lamp at the far right corner: the top right brightens most
    gain = second - nominal
    assert gain.mean() > 8 and gain[20:60, 560:620].mean() > gain[400:440, 20:80].mean() + 1


def test_table(nominal):
    colour = render("table-colour")[TABLE_PATCH].mean(axis=(0, 1))
    assert colour[2] > colour[0] and nominal[TABLE_PATCH].mean(axis=(0, 1))[2] < nominal[TABLE_PATCH].mean(axis=(0, 1))[0]
    texture = render("table-texture")
    def grain(image):
        return image[TABLE_PATCH].std(axis=(0, 1)).mean()  # per channel: the flecks, not the colour
    assert grain(texture) > 3 * grain(nominal) + 3


def test_puck(nominal):
    centre = cell_box(PUCK_CELL, 0.2)
    shade = render("puck-shade")[centre].mean()
    assert nominal[centre].mean() + 10 < shade < 0.5 * nominal[TABLE_PATCH].mean()  # grey, still dark
    for name, scale in (("puck-small", 0.9), ("puck-large", 1.1)):
        assert dark_pixels(render(name)) / dark_pixels(nominal) == pytest.approx(scale**2, abs=0.06)


def test_distractor_stands_on_its_cell_only(nominal):
    image = render("distractor")
    blue = (image[..., 2] > image[..., 0] + 60)
    rows, cols = cell_box(DISTRACTOR_CELL, 0.5)
    inside = np.count_nonzero(blue[rows, cols])
    assert inside > 0.5 * blue[rows, cols].size
    assert np.count_nonzero(blue) - inside < 0.5 * inside  # the block's sides at most, nowhere else
    assert not np.any(nominal[..., 2] > nominal[..., 0] + 60)


def test_noise_and_blur(nominal):
    first, second = render("noise", frames=2)
    assert np.std(first - nominal) == pytest.approx(NOISE_SIGMA, rel=0.15)
    assert np.std(first - second) > NOISE_SIGMA  # fresh noise in every frame
    def sharpness(image):
        return np.abs(np.diff(image.mean(axis=2), axis=1)).mean()
    assert sharpness(render("blur")) < 0.7 * sharpness(nominal)


def test_sleeve_colour_dresses_the_arm_not_the_hand():
    plain, sleeved = render(None, human=True), render("sleeve-colour", human=True)
    sleeve = np.array(SLEEVE_RGBA[:3]) * 255
    def sleeve_pixels(image):
        return np.count_nonzero((image[..., 2] > image[..., 0] + 40) & (image[..., 2] > 60))
    assert sleeve_pixels(sleeved) > 2000 and sleeve_pixels(plain) == 0
    assert sleeve[2] > sleeve[0]
    skin = (sleeved[..., 0] > sleeved[..., 2] + 40) & (sleeved[..., 0] > 150)
    assert np.count_nonzero(skin) > 100  # the hand stays bare


def test_the_robot_keeps_the_nominal_puck_size():
    driver = open_driver("sim+kinematic+perturb=puck-large")
    assert driver.world.puck_diameter == pytest.approx(1.1 * NOMINAL.puck_diameter)
    assert driver.workspace.puck_diameter == NOMINAL.puck_diameter  # what the locator and planner use


def test_camera_moved_is_recalibrated_from_its_image_and_the_true_pose_is_never_read(tmp_path):
    import dataclasses

    from lfp_baxter.drivers.mujoco_sim import MujocoSimDriver, SimConfig

    # Calibrated from the moved camera's own image of the grid, as `lfp calibrate` does (the sim
    # does it at connect; `lfp calibrate` writes the same calibration to a folder).
    with open_driver("sim+kinematic+perturb=camera-moved") as driver:
        calibration = driver.calibration
    calibration.save(tmp_path / "cal")
    np.testing.assert_allclose(calibration.pose.position - NOMINAL.camera.position, CAMERA_SHIFT_M, atol=0.003)
    turn = calibration.pose.rotation_base_from_optical @ NOMINAL.camera.rotation_base_from_optical.T
    angle = np.degrees(np.arccos(np.clip((np.trace(turn) - 1) / 2, -1, 1)))
    assert angle == pytest.approx(CAMERA_TILT_DEG, abs=0.2)
    # The robot's side gets by on that calibration alone: with the pose in what it knows of its
    # world made unreadable (NaN) before it connects, it still locates the puck and describes the
    # calibrated camera. The world (the sim's truth) keeps the moved camera.
    driver = MujocoSimDriver(SimConfig(motion="kinematic", perturbation="camera-moved", calibration_dir=tmp_path / "cal"))
    assert np.allclose(driver.world.camera.position - NOMINAL.camera.position, CAMERA_SHIFT_M)
    unknown = dataclasses.replace(NOMINAL.camera, position=np.full(3, np.nan), xyaxes=np.full(6, np.nan))
    driver.workspace = dataclasses.replace(driver.workspace, camera=unknown)
    with driver:
        driver.reset_puck(Cell(11, 6))
        sighting = driver.locate_puck()
        assert sighting.found and sighting.cell == Cell(11, 6)
        assert np.allclose(driver.describe()["camera"]["position_m"], calibration.pose.position)


# -- parametric perturbations and combinations -------------------------------------------------
def test_combinations_parse_and_need_what_any_part_needs():
    assert get_perturbation("noise") is PERTURBATIONS["noise"]  # a name alone: the named scene itself
    combo = get_perturbation("light=0.6, noise=8 ,camera-moved")
    assert combo.name == "light=0.6,noise=8,camera-moved"
    assert combo.recalibrate and not combo.demonstrations and combo.spec and combo.frame and combo.world
    both = get_perturbation("distractor,sleeve-colour,puck-size=1.2")
    assert both.avoid_cells == (DISTRACTOR_CELL,) and both.demonstrations and not both.recalibrate
    summary = both.summary()
    assert summary == json.loads(json.dumps(summary))
    assert summary["avoid_cells"] == [[DISTRACTOR_CELL.x, DISTRACTOR_CELL.y]]
    assert all(get_perturbation(f"camera-{k}=0.01").recalibrate for k in ("shift", "tilt"))
    assert not any(get_perturbation(t).recalibrate for t in ("light=2", "jpeg=70", "puck-size=0.9"))
    # World edits in order: the puck's size, the table's colour, the camera moved along the fixed direction.
    world = get_perturbation("puck-size=1.2,table-rgb=0.1:0.2:0.3,camera-shift=0.05,puck-size=0.5")\
        .world_workspace(NOMINAL)
    assert world.puck_diameter == pytest.approx(NOMINAL.puck_diameter * 0.6)
    np.testing.assert_allclose(world.table_rgba, [0.1, 0.2, 0.3, 1.0])
    np.testing.assert_allclose(world.camera.position - NOMINAL.camera.position,
                               0.05 * CAMERA_SHIFT_M / np.linalg.norm(CAMERA_SHIFT_M))
    # The driver spec carries a combination whole (its parts hold no '+'); nothing connects here.
    driver = open_driver("sim+kinematic+perturb=light=0.6,noise=8,camera-moved")
    assert driver.perturbation.recalibrate and driver.config.motion == "kinematic"
    assert driver.world.camera.position[0] != NOMINAL.camera.position[0]


@pytest.mark.parametrize("text, says", [
    ("light=abc", "'abc' is not a number; expected light=F"),
    ("light=0", "F must be 0.05..5"),
    ("noise=-1", "SIGMA must be 0..128"),
    ("jpeg=50.5", "Q must be a whole number in 1..100"),
    ("tint=1:1", "expected tint=R:G:B"),
    ("lamp=0:95:0.2", "EL must be 5..90"),
    ("light=0.6,fog=3", "bad perturbation part 'fog=3' in 'light=0.6,fog=3': unknown parametric perturbation 'fog'"),
    ("noise,,blur", "bad perturbation part '' in 'noise,,blur': an empty part"),
    ("blur,foggy", "unknown perturbation 'foggy'; known: light-dim, .*camera-moved; "
                   "parametric: light=F, .*camera-tilt=DEGREES"),
    ("", "no perturbation given"),
    ("light-ramp=0.4", "expected light-ramp=F:N"),
    ("light-ramp=0.4:0", "N must be a whole number of frames in 1..1e\\+06, or seconds"),
    ("light-ramp=0.4:2.5", "N must be a whole number of frames"),
    ("light-ramp=9:50", "F must be 0.05..5"),
    ("light-ramp=0.4:xs", "'xs' is not a number; expected light-ramp=F:N"),
    ("light-step=2:-1", "K must be a whole number of frames in 0..1e\\+06"),
    ("flicker=1.5:10", "A must be 0..0.95"),
    ("flicker=0.2:1", "P must be a whole number of frames in 2..1e\\+06"),
    ("camera-knock=1:0", "expected camera-knock=PX:DEG:K"),
    ("camera-knock=-1:0:40", "PX must be 0..50"),
    ("camera-knock=1:30:40", "DEG must be -20..20"),
    ("shadow=0.5:10:2s", "K and N must be all frames or all seconds"),
    ("shadow=1.5:10:20", "D must be 0..1"),
    ("noise=3,object-drop=4.5", "bad perturbation part 'object-drop=4.5' in 'noise=3,object-drop=4.5': K must be a whole"),
    ("object-drop=3,object-drop=5", "at most one object-drop"),
])
def test_bad_perturbations_are_refused_naming_the_part(text, says):
    with pytest.raises(ValueError, match=says):
        get_perturbation(text)


def test_changes_over_time_parse_into_their_parts_and_the_summary_names_them():
    from lfp_baxter.drivers.mujoco_sim import changes_over_time as over_time
    from lfp_baxter.drivers.mujoco_sim.perturbations import KNOCK_IMAGE_DIRECTION
    ramp = get_perturbation("light-ramp=0.4:50")
    assert ramp.over_time == (over_time.LightRamp("light-ramp=0.4:50", 0.4, over_time.Moment(50)),)
    assert not (ramp.spec or ramp.world or ramp.frame or ramp.recalibrate)  # nothing before the run
    assert get_perturbation("light-ramp=2:30s").over_time[0].over == over_time.Moment(30.0, seconds=True)
    assert get_perturbation("light-step=0.5:12s").over_time[0].start == over_time.Moment(12.0, seconds=True)
    knock = get_perturbation("camera-knock=0:0.5:40").over_time[0]
    assert (knock.pixels, knock.degrees, knock.start) == (0.0, 0.5, over_time.Moment(40))
    assert knock.axis == tuple(CAMERA_TILT_AXIS) and knock.image_direction == KNOCK_IMAGE_DIRECTION
    assert np.hypot(*KNOCK_IMAGE_DIRECTION) == pytest.approx(1) and min(np.abs(KNOCK_IMAGE_DIRECTION)) > 0.3
    shadow = get_perturbation("shadow=0.6:5s:3s").over_time[0]
    assert (shadow.depth, shadow.start, shadow.over) == (0.6, over_time.Moment(5, True), over_time.Moment(3, True))
    drop = get_perturbation("object-drop=7")
    assert drop.spec is not None and drop.avoid_cells == ()  # the block is built hidden, beside the grid
    combo = get_perturbation("light=0.6,flicker=0.1:20,noise=4,camera-knock=2:0:40")
    assert combo.spec and combo.frame and [type(c) for c in combo.over_time] == [over_time.Flicker,
                                                                                 over_time.CameraKnock]
    summary = combo.summary()
    assert summary["changes_over_time"] == ["flicker=0.1:20", "camera-knock=2:0:40"]
    assert summary == json.loads(json.dumps(summary)) and get_perturbation("noise").summary()["changes_over_time"] == []
    assert "the robot keeps its calibration" in get_perturbation("camera-knock=2:0:40").description


def test_bad_parts_fail_in_the_driver_spec_too():
    with pytest.raises(ValueError, match="bad perturbation part 'noise=x'"):
        open_driver("sim+perturb=blur,noise=x")
    with pytest.raises(ValueError, match="at most one perturb"):
        open_driver("sim+perturb=noise+perturb=blur")


def test_every_kind_is_exercised_below():
    assert set(KINDS) == {"light", "tint", "light-from", "lamp", "table-rgb", "table-speckle", "puck-shade",
                          "puck-size", "noise", "blur", "jpeg", "camera-shift", "camera-tilt",
                          # changes over time: rendered in test_changing_world.py
                          "light-ramp", "light-step", "flicker", "camera-knock", "shadow", "object-drop"}


def test_parametric_lights(nominal):
    dim, bright = render("light=0.5"), render("light=1.5")
    assert dim.mean() == pytest.approx(0.5 * nominal.mean(), rel=0.1)
    assert render("light=0.6").mean() == pytest.approx(render("light-dim").mean(), abs=0.01)  # the named one
    assert bright.mean() > 1.25 * nominal.mean()
    warm = render("tint=1.15:1:0.85")[TABLE_PATCH].mean(axis=(0, 1))
    plain = nominal[TABLE_PATCH].mean(axis=(0, 1))
    assert warm[0] / warm[2] > 1.25 * plain[0] / plain[2] and warm[1] == pytest.approx(plain[1], rel=0.05)
    def left_minus_right(image):
        return image[150:330, 20:80].mean() - image[150:330, 560:620].mean()
    # From the robot's left (azimuth 90), low: the image's left side lit more; a lamp adds light.
    assert left_minus_right(render("light-from=90:40")) > left_minus_right(nominal) + 3
    assert (render("lamp=-45:40:0.3") - nominal).mean() > 8


def test_parametric_table_and_puck(nominal):
    colour = render("table-rgb=0.2:0.5:0.2")[TABLE_PATCH].mean(axis=(0, 1))
    assert colour[1] > 1.8 * colour[0] and colour[1] > 1.8 * colour[2]
    def grain(image):
        return image[TABLE_PATCH].std(axis=(0, 1)).mean()
    assert grain(render("table-speckle=0.3")) > grain(render("table-texture")) > 3 * grain(nominal) + 3
    centre = cell_box(PUCK_CELL, 0.2)
    assert render("puck-shade=0.12")[centre].mean() == pytest.approx(render("puck-shade")[centre].mean(), abs=0.5)
    assert render("puck-shade=0.3")[centre].mean() > render("puck-shade=0.12")[centre].mean() + 20
    assert dark_pixels(render("puck-size=1.2")) / dark_pixels(nominal) == pytest.approx(1.44, abs=0.08)


def test_parametric_frame_effects(nominal):
    assert np.array_equal(render("noise=0"), nominal) and np.array_equal(render("blur=0"), nominal)
    first, second = render("noise=4", frames=2)
    assert np.std(first - nominal) == pytest.approx(4, rel=0.15) and np.std(first - second) > 4
    def sharpness(image):
        return np.abs(np.diff(image.mean(axis=2), axis=1)).mean()
    assert sharpness(render("blur=2")) < sharpness(render("blur=0.7")) < 0.9 * sharpness(nominal)
    coarse, fine = render("jpeg=20"), render("jpeg=95")
    assert 0 < np.abs(fine - nominal).mean() < np.abs(coarse - nominal).mean() < 5
    # In order: dimmed, then noise on the dimmed frame.
    combo = render("light=0.5,noise=4")
    assert combo.mean() == pytest.approx(render("light=0.5").mean(), abs=0.3)
    assert np.std(combo - render("light=0.5")) == pytest.approx(4, rel=0.15)


def test_camera_shift_and_tilt_are_recovered_by_calibration():
    with open_driver("sim+kinematic+perturb=camera-shift=0.02,camera-tilt=2") as driver:
        pose = driver.calibration.pose
        driver.reset_puck(Cell(2, 7))
        assert driver.locate_puck().cell == Cell(2, 7)
    np.testing.assert_allclose(pose.position - NOMINAL.camera.position,
                               0.02 * CAMERA_SHIFT_M / np.linalg.norm(CAMERA_SHIFT_M), atol=0.003)
    turn = pose.rotation_base_from_optical @ NOMINAL.camera.rotation_base_from_optical.T
    angle = np.degrees(np.arccos(np.clip((np.trace(turn) - 1) / 2, -1, 1)))
    assert angle == pytest.approx(2.0, abs=0.2)
    axis = np.array([turn[2, 1] - turn[1, 2], turn[0, 2] - turn[2, 0], turn[1, 0] - turn[0, 1]])
    assert abs(axis @ CAMERA_TILT_AXIS) / (np.linalg.norm(axis) * np.linalg.norm(CAMERA_TILT_AXIS)) > 0.95
