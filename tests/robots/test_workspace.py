"""robots/workspace.py: the toml's geometry, read back as cell positions, corners and a camera."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from lfp_baxter.core.grid import GRID, Cell
from lfp_baxter.robots.workspace import DEFAULT_WORKSPACE_FILE, load_workspace

RAW = tomllib.loads(DEFAULT_WORKSPACE_FILE.read_text())
CELL = RAW["grid"]["cell_size_m"]
CENTRE = np.array(RAW["grid"]["centre_xy_m"])
# workspace.toml: grid columns (image x) run along base -y, rows (image y) along base +x.
COLUMN_AXIS = np.array([0.0, -1.0])
ROW_AXIS = np.array([1.0, 0.0])


@pytest.fixture(scope="module")
def ws():
    return load_workspace()


def expected_centre(cell: Cell) -> np.ndarray:
    """Cell centre from the toml alone: offsets from the grid centre in whole cells."""
    dx = (cell.x - (GRID.columns - 1) / 2) * CELL
    dy = (cell.y - (GRID.rows - 1) / 2) * CELL
    return CENTRE + dx * COLUMN_AXIS + dy * ROW_AXIS


def test_default_file_parses(ws):
    assert ws.grid == GRID
    assert ws.cell_size == pytest.approx(CELL)
    np.testing.assert_allclose(ws.grid_centre_xy, CENTRE)
    assert ws.table_top_z == pytest.approx(RAW["table"]["top_z_m"])
    assert ws.puck_diameter == pytest.approx(RAW["puck"]["diameter_m"])
    assert ws.camera.width == RAW["camera"]["width"]
    assert ws.camera.height == RAW["camera"]["height"]
    assert ws.floor_z == RAW["floor"]["z_m"] == -0.93
    # The declared axes are the ones the toml's comment describes.
    np.testing.assert_allclose(ws.column_axis, COLUMN_AXIS)
    np.testing.assert_allclose(ws.row_axis, ROW_AXIS)


@pytest.mark.parametrize("cell", [Cell(0, 0), Cell(14, 8), Cell(7, 4), Cell(14, 0), Cell(0, 8)])
def test_cell_centres_follow_the_toml_geometry(ws, cell):
    np.testing.assert_allclose(ws.cell_centre_xy(cell), expected_centre(cell), atol=1e-12)


def test_named_cells_in_numbers(ws):
    # (0, 0): 7 columns toward base +y and 4 rows toward the robot from the centre.
    np.testing.assert_allclose(ws.cell_centre_xy(Cell(0, 0)), CENTRE + [-4 * CELL, 7 * CELL], atol=1e-12)
    np.testing.assert_allclose(ws.cell_centre_xy(Cell(14, 8)), CENTRE + [4 * CELL, -7 * CELL], atol=1e-12)
    np.testing.assert_allclose(ws.cell_centre_xy(Cell(7, 4)), CENTRE, atol=1e-12)


def test_puck_rest_position_sits_on_the_table(ws):
    p = ws.puck_rest_position(Cell(3, 2))
    np.testing.assert_allclose(p[:2], expected_centre(Cell(3, 2)), atol=1e-12)
    assert p[2] == pytest.approx(ws.table_top_z + ws.puck_height / 2)


def test_off_grid_cell_is_refused(ws):
    with pytest.raises(ValueError, match="off the"):
        ws.cell_centre_xy(Cell(15, 0))


def test_nearest_cell_inverts_cell_centre(ws):
    cells = list(ws.grid.cells())
    assert len(cells) == 135
    for cell in cells:
        found, distance = ws.nearest_cell(ws.cell_centre_xy(cell))
        assert found == cell
        assert distance < 1e-9


def test_nearest_cell_of_an_offset_point(ws):
    offset = np.array([0.3, -0.4]) * CELL  # 0.5 cell away, still inside the cell
    found, distance = ws.nearest_cell(ws.cell_centre_xy(Cell(5, 5)) + offset)
    assert found == Cell(5, 5)
    assert distance == pytest.approx(0.5 * CELL)


def test_grid_corners_span_the_grid(ws):
    corners = ws.grid_corners_xy()
    assert corners.shape == (4, 2)
    width, height = GRID.columns * CELL, GRID.rows * CELL
    sides = np.linalg.norm(np.roll(corners, -1, axis=0) - corners, axis=1)
    np.testing.assert_allclose(sides, [width, height, width, height], atol=1e-12)
    # A rectangle (right angles), centred on the grid centre.
    np.testing.assert_allclose(corners.mean(axis=0), CENTRE, atol=1e-12)
    diagonals = np.linalg.norm(corners[2] - corners[0]), np.linalg.norm(corners[3] - corners[1])
    np.testing.assert_allclose(diagonals, math.hypot(width, height), atol=1e-12)
    # Corner 0 is the outer corner of cell (0, 0), corner 2 that of cell (14, 8).
    half = CELL / 2
    np.testing.assert_allclose(corners[0], expected_centre(Cell(0, 0)) - half * COLUMN_AXIS - half * ROW_AXIS,
                               atol=1e-12)
    np.testing.assert_allclose(corners[2], expected_centre(Cell(14, 8)) + half * COLUMN_AXIS + half * ROW_AXIS,
                               atol=1e-12)
    # Extents along the base axes: 15 cells along y, 9 along x.
    assert np.ptp(corners[:, 1]) == pytest.approx(width)
    assert np.ptp(corners[:, 0]) == pytest.approx(height)


# -- errors ------------------------------------------------------------------------------------

def write_variant(tmp_path: Path, old: str, new: str) -> Path:
    text = DEFAULT_WORKSPACE_FILE.read_text()
    assert old in text, f"test setup: {old!r} not in the default workspace file"
    path = tmp_path / "workspace.toml"
    path.write_text(text.replace(old, new, 1))
    return path


def test_missing_file(tmp_path):
    missing = tmp_path / "nowhere.toml"
    with pytest.raises(FileNotFoundError, match="not found") as info:
        load_workspace(missing)
    assert str(missing) in str(info.value)


def test_invalid_toml(tmp_path):
    path = write_variant(tmp_path, "cell_size_m = 0.04", "cell_size_m = = 0.04")
    with pytest.raises(ValueError, match="not valid TOML") as info:
        load_workspace(path)
    assert str(path) in str(info.value)


@pytest.mark.parametrize(
    "old, new, name",
    [
        ("cell_size_m = 0.04\n", "", "cell_size_m"),
        ("fovy_deg = 26.0\n", "", "fovy_deg"),
        ("[camera]", "[kamera]", "camera"),
    ],
)
def test_missing_key_is_named(tmp_path, old, new, name):
    with pytest.raises(ValueError, match=f"lacks the entry '{name}'"):
        load_workspace(write_variant(tmp_path, old, new))


@pytest.mark.parametrize(
    "old, new, name",
    [
        ("centre_xy_m = [0.64, -0.26]", "centre_xy_m = [0.64]", "grid.centre_xy_m"),  # the grid's
        ("position_m = [0.64, -0.26, 1.37]", "position_m = [0.64, -0.26]", "camera.position_m"),
        ("xyaxes = [0.0, -1.0, 0.0, 1.0, 0.0, 0.0]", "xyaxes = [0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 1.0]",
         "camera.xyaxes"),
        ("rgba = [0.02, 0.02, 0.02, 1.0]", "rgba = [0.02, 0.02, nan, 1.0]", "puck.rgba"),
    ],
)
def test_bad_vector_is_named(tmp_path, old, new, name):
    with pytest.raises(ValueError, match=f"{name} must be"):
        load_workspace(write_variant(tmp_path, old, new))


def test_non_positive_size_and_bad_fov(tmp_path):
    with pytest.raises(ValueError, match="positive"):
        load_workspace(write_variant(tmp_path, "cell_size_m = 0.04", "cell_size_m = 0.0"))
    with pytest.raises(ValueError, match="field of view"):
        load_workspace(write_variant(tmp_path, "fovy_deg = 26.0", "fovy_deg = 180.0"))


# -- camera ------------------------------------------------------------------------------------

def test_intrinsics_follow_fovy_and_image_size(ws):
    cam = ws.camera
    K = cam.intrinsics
    f = (cam.height / 2) / math.tan(math.radians(RAW["camera"]["fovy_deg"]) / 2)
    assert K.shape == (3, 3)
    assert K[0, 0] == pytest.approx(f) and K[1, 1] == pytest.approx(f)  # square pixels
    assert K[0, 1] == 0.0 and K[1, 0] == 0.0
    np.testing.assert_array_equal(K[2], [0.0, 0.0, 1.0])
    # Centred principal point, OpenCV pixel-centre convention.
    assert K[0, 2] == pytest.approx((cam.width - 1) / 2)
    assert K[1, 2] == pytest.approx((cam.height - 1) / 2)
    # The vertical field of view comes back from K.
    assert 2 * math.degrees(math.atan(cam.height / 2 / K[1, 1])) == pytest.approx(cam.fovy_deg)
    assert cam.as_dict()["K"] == K.tolist()


def test_optical_rotation_is_proper_and_looks_down(ws):
    R = ws.camera.rotation_base_from_optical
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    np.testing.assert_allclose(R[:, 2], [0.0, 0.0, -1.0], atol=1e-12)  # optical z: down at the table
    # Image right is the toml's camera x axis; image down is minus its y (up) axis.
    np.testing.assert_allclose(R[:, 0], RAW["camera"]["xyaxes"][:3], atol=1e-12)
    np.testing.assert_allclose(R[:, 1], -np.array(RAW["camera"]["xyaxes"][3:]), atol=1e-12)
    # The camera sits above the table top, over the grid centre.
    assert ws.camera.position[2] > ws.table_top_z
    np.testing.assert_allclose(ws.camera.position[:2], CENTRE, atol=1e-12)


def test_the_scale_is_the_cell_against_the_reference_cell(ws):
    """Baxter's table is the reference: its scale is exactly 1, so every length written for a 4 cm
    cell is used as it is; the SO-101's table (1.8 cm cells) scales them by 0.45."""
    from lfp_baxter.robots.description import load_robot
    from lfp_baxter.robots.workspace import REFERENCE_CELL_SIZE_M

    assert ws.scale == 1.0 and REFERENCE_CELL_SIZE_M == ws.cell_size
    so101 = load_robot("so101").workspace()
    assert so101.scale == pytest.approx(0.45, abs=1e-12)
    assert so101.scale * REFERENCE_CELL_SIZE_M == pytest.approx(so101.cell_size, abs=1e-15)
