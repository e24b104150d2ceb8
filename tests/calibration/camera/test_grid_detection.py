"""calibration/camera/grid_detection.py: the grid is found, and the camera's pose calibrated from it, in
rooms unlike the nominal one (light from 40% to 200%, other tables, noise, blur, bright bands that
are no grid lines), and an image that does not show the whole grid is refused, saying what it saw."""

from __future__ import annotations

import dataclasses

import cv2
import mujoco
import numpy as np
import pytest

from lfp_baxter.calibration.camera.camera_pose import workspace_camera
from lfp_baxter.calibration.camera.grid_detection import GridNotFoundError, detect_grid_intersections
from lfp_baxter.calibration.camera.pose_estimation import calibrate_pose
from lfp_baxter.drivers.mujoco_sim.camera import render_empty_table
from lfp_baxter.drivers.mujoco_sim.perturbations import PERTURBATIONS, scale_lights
from lfp_baxter.robots.workspace import load_workspace

NOMINAL = load_workspace()




def _table(rgb):
    return {"world": lambda ws: dataclasses.replace(ws, table_rgba=np.array([*rgb, 1.0]))}


def _speckle(spec, ws):
    # stronger than table-texture: a third of the texels, at a third of the table's shade
    base = np.asarray(ws.table_rgba[:3])
    spec.add_texture(name="speckle", type=mujoco.mjtTexture.mjTEXTURE_2D, builtin=mujoco.mjtBuiltin.mjBUILTIN_FLAT,
                     mark=mujoco.mjtMark.mjMARK_RANDOM, random=0.35, rgb1=list(base), rgb2=list(base),
                     markrgb=list(base * 0.35), width=512, height=512)
    material = spec.add_material(name="speckle", texrepeat=[3, 3], texuniform=True)
    material.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "speckle"
    spec.geom("table").material = "speckle"
    spec.geom("table").rgba = [1, 1, 1, 1]


def _tape(offset_cells: float):
    """White tape (8 mm, longer than the grid) along the rows, ``offset_cells`` above the bottom line:
    a bright thin band as long as a grid line that is not one."""
    def edit(spec, ws):
        position = ws.grid_centre_xy + (offset_cells - ws.grid.rows / 2) * ws.cell_size * ws.row_axis
        spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.004, 17 * ws.cell_size / 2, 0.0005],
                                pos=[*position, ws.table_top_z + 0.0006], rgba=[0.95, 0.95, 0.95, 1],
                                contype=0, conaffinity=0, group=0)
    return {"spec": edit}


def _sheet(rgb, fraction: float):
    """A sheet lying over the grid's left ``fraction``."""
    def edit(spec, ws):
        width, depth = ws.grid.columns * ws.cell_size + 0.04, ws.grid.rows * ws.cell_size + 0.04
        x, y = ws.grid_centre_xy
        spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[depth / 2, width * fraction / 2, 0.001],
                                pos=[x, y + width * (1 - fraction) / 2, ws.table_top_z + 0.002],
                                rgba=[*rgb, 1], contype=0, conaffinity=0, group=0)
    return {"spec": edit}


def _noise(sigma):
    def effect(image):
        rng = np.random.default_rng(0)
        return np.clip(np.rint(image + rng.normal(0.0, sigma, image.shape)), 0, 255).astype(np.uint8)
    return {"frame": effect}


def _blur(sigma):
    return {"frame": lambda image: cv2.GaussianBlur(image, (0, 0), sigma)}


def _perturbation(name):
    p = PERTURBATIONS[name]
    return {"world": p.world, "spec": p.spec}


def _camera_back(metres):
    return {"world": lambda ws: dataclasses.replace(
        ws, camera=dataclasses.replace(ws.camera, position=ws.camera.position + [-metres, 0, 0]))}


CONDITIONS = {
    "nominal": {},
    **{f"light x{f:g}": {"spec": scale_lights(f)} for f in (0.4, 0.6, 1.35, 2.0)},
    "light-side": _perturbation("light-side"),
    "second-light": _perturbation("second-light"),
    "table-colour": _perturbation("table-colour"),
    "light grey table": _table((0.7, 0.7, 0.7)),
    "dark green table": _table((0.10, 0.30, 0.12)),
    "table-texture": _perturbation("table-texture"),
    "strong speckle": {"spec": _speckle},
    "distractor": _perturbation("distractor"),
    "noise 8": _noise(8), "noise 16": _noise(16),
    **{f"blur {s}": _blur(s) for s in (1, 2, 3)},
    "tape beside the grid": _tape(-1.5),
    "tape across a row of cells": _tape(4.5),
    "camera-moved": _perturbation("camera-moved"),
}
REFUSED = {
    "grid partly covered": _sheet((0.5, 0.5, 0.5), 1 / 3),
    "grid covered by a white sheet": _sheet((0.95, 0.95, 0.95), 1.0),
    "grid partly out of view": _camera_back(0.45),
    "no grid in view": _camera_back(0.6),
    "table overexposed": {**_table((0.7, 0.7, 0.7)), "spec": scale_lights(1.35)},
}


def _render(world=None, spec=None, frame=None):
    """The empty scene's antialiased image (as calibration takes it), and the world's workspace."""
    ws = world(NOMINAL) if world else NOMINAL
    image = render_empty_table(ws, spec)
    return (frame(image) if frame else image), ws


@pytest.fixture(scope="module")
def renders():
    """Each condition rendered once (frame effects on the nominal render)."""
    cache = {}

    def get(name, condition):
        if name not in cache:
            if condition.get("frame") and not (condition.get("world") or condition.get("spec")):
                image, ws = get("nominal", {})
                cache[name] = condition["frame"](image), ws
            else:
                cache[name] = _render(**condition)
        return cache[name]
    return get


@pytest.mark.parametrize("name", list(CONDITIONS))
def test_the_camera_is_calibrated_within_a_millimetre_or_so(renders, name):
    image, world = renders(name, CONDITIONS[name])
    info, true_pose = workspace_camera(world.camera)
    fit = calibrate_pose(image, info, NOMINAL)  # the robot knows the nominal grid and intrinsics
    error_mm = 1000 * np.linalg.norm(fit.pose.position - true_pose.position)
    assert fit.points == 160 and fit.reprojection_rms_px < 0.3, fit
    assert error_mm < 1.5, error_mm


@pytest.mark.parametrize("name", ["light x1.35", "tape beside the grid", "tape across a row of cells"])
def test_the_crossings_are_where_the_true_camera_sees_them(renders, name):
    """Where a bright band that is no grid line is in view (the floor beyond the table, tape)."""
    image, _ = renders(name, CONDITIONS[name])
    expected = NOMINAL.camera.project(NOMINAL.grid_line_intersections().reshape(-1, 3)).reshape(10, 16, 2)
    assert np.abs(detect_grid_intersections(image, NOMINAL.grid).points - expected).max() < 0.5


@pytest.mark.parametrize("degrees", [4.0, 9.0])
def test_a_camera_turned_about_its_axis(renders, degrees):
    image, _ = renders("nominal", {})
    turn = cv2.getRotationMatrix2D((320.0, 240.0), degrees, 1.0)
    turned = cv2.warpAffine(image, turn, (640, 480), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    expected = NOMINAL.camera.project(NOMINAL.grid_line_intersections().reshape(-1, 3))
    expected = (np.column_stack([expected, np.ones(len(expected))]) @ turn.T).reshape(10, 16, 2)
    assert np.abs(detect_grid_intersections(turned, NOMINAL.grid).points - expected).max() < 0.5


@pytest.mark.parametrize("name, message", [
    ("grid partly covered", r"found 10 horizontal and 1[01] vertical grid lines, expected 10 and 16"),
    ("grid covered by a white sheet", r"found 0 horizontal and 0 vertical grid lines, expected 10 and 16"),
    ("grid partly out of view", r"found 2 horizontal and 16 vertical grid lines, expected 10 and 16"),
    ("no grid in view", r"found 0 horizontal and 0 vertical .* bright bands seen"),
    ("table overexposed", r"found 0 horizontal .* image median 255/255, [5-9]\d% of it saturated"),
])
def test_an_image_without_the_whole_grid_is_refused_saying_what_it_saw(renders, name, message):
    image, _ = renders(name, REFUSED[name])
    with pytest.raises(GridNotFoundError, match=message):
        detect_grid_intersections(image, NOMINAL.grid)


def test_a_black_image_is_refused():
    with pytest.raises(GridNotFoundError, match=r"found 0 horizontal and 0 vertical .* median 0/255"):
        detect_grid_intersections(np.zeros((480, 640, 3), np.uint8), NOMINAL.grid)
    with pytest.raises(ValueError, match="H x W x 3 uint8"):
        detect_grid_intersections(np.zeros((480, 640), np.uint8), NOMINAL.grid)
