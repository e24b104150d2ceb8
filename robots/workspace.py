"""Typed access to ``robots/workspace.toml``: the floor, the table, the grid on it, the puck, the
camera, the human's arm. The robot's own facts are its ``robots/<name>/robot.toml``
(``lfp_baxter.robots.description``)."""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lfp_baxter.core.grid import GRID, Cell, Grid

DEFAULT_WORKSPACE_FILE = Path(__file__).resolve().parent / "workspace.toml"
# The cell every length written in code (grasp heights, tolerances, the hand's pose, the
# perturbations' sizes) was chosen for: Baxter's table's. On another table they scale by
# ``Workspace.scale`` (the one rule: robots/workspace.toml's header, docs/architecture.md).
REFERENCE_CELL_SIZE_M = 0.04
LINE_THICKNESS_M = 0.0004  # the painted grid lines' thickness, at the reference cell


def _vec(values, n: int, name: str) -> np.ndarray:
    array = np.asarray(values, dtype=float)
    if array.shape != (n,) or not np.all(np.isfinite(array)):
        raise ValueError(f"workspace: {name} must be {n} finite numbers, got {values!r}")
    return array


@dataclass(frozen=True)
class CameraConfig:
    width: int
    height: int
    fovy_deg: float
    position: np.ndarray  # in the base frame
    xyaxes: np.ndarray  # camera x (image right) and y (image up) axes in the base frame

    @property
    def focal_px(self) -> float:
        return 0.5 * self.height / math.tan(math.radians(self.fovy_deg) / 2.0)

    @property
    def intrinsics(self) -> np.ndarray:
        """Pinhole matrix K of the ideal (undistorted) camera, OpenCV convention.

        OpenCV puts pixel centres at integer coordinates, so the optical axis of a centred camera
        (between the two middle pixels of an even-sized image) is at ((w - 1) / 2, (h - 1) / 2).
        """
        f = self.focal_px
        cx, cy = (self.width - 1) / 2.0, (self.height - 1) / 2.0
        return np.array([[f, 0.0, cx], [0.0, f, cy], [0.0, 0.0, 1.0]])

    @property
    def rotation_base_from_optical(self) -> np.ndarray:
        """Rotation of the OpenCV optical frame (x right, y down, z forward) in the base frame."""
        x_axis, y_up = self.xyaxes[:3], self.xyaxes[3:]
        z_forward = np.cross(y_up, x_axis)  # the camera looks along -z of its (x, y_up) frame
        return np.column_stack([x_axis, -y_up, z_forward])

    def project(self, points_base) -> np.ndarray:
        """Pixel coordinates (u, v) of points given in the base frame (N x 3 -> N x 2)."""
        points = np.atleast_2d(np.asarray(points_base, dtype=float))
        in_camera = (points - self.position) @ self.rotation_base_from_optical
        if np.any(in_camera[:, 2] <= 0):
            raise ValueError("a point lies behind the camera")
        uv1 = (in_camera / in_camera[:, 2:3]) @ self.intrinsics.T
        return uv1[:, :2]

    def as_dict(self) -> dict:
        return {
            "width": self.width,
            "height": self.height,
            "fovy_deg": self.fovy_deg,
            "K": self.intrinsics.tolist(),
            "position_m": self.position.tolist(),
            "rotation_base_from_optical": self.rotation_base_from_optical.tolist(),
        }


@dataclass(frozen=True)
class Workspace:
    grid: Grid
    cell_size: float
    grid_centre_xy: np.ndarray
    line_width: float
    line_rgba: np.ndarray
    table_top_z: float
    table_size_xy: np.ndarray
    table_centre_xy: np.ndarray
    table_thickness: float
    table_rgba: np.ndarray
    puck_diameter: float
    puck_height: float
    puck_mass: float
    puck_rgba: np.ndarray
    camera: CameraConfig
    human: dict
    floor_z: float

    # The grid's image axes in the base frame (see workspace.toml).
    column_axis = np.array([0.0, -1.0])  # grid +x
    row_axis = np.array([1.0, 0.0])  # grid +y

    @property
    def line_thickness(self) -> float:
        """The grid lines are painted strips this thick on the table top (0.4 mm on the reference table)."""
        return LINE_THICKNESS_M * self.scale

    @property
    def scale(self) -> float:
        """This table's size against the reference table's (``cell_size / REFERENCE_CELL_SIZE_M``):
        the factor on every length written in code for a 4 cm cell (1.0 on Baxter's table, so its
        values are unchanged bit for bit)."""
        return self.cell_size / REFERENCE_CELL_SIZE_M

    def grid_line_intersections(self) -> np.ndarray:
        """Base-frame centres of the painted line crossings, ``[j, i]`` = column line i x row line j
        (``(rows + 1) x (columns + 1) x 3``), at the paint's top surface: what a camera sees."""
        i = np.arange(self.grid.columns + 1) - self.grid.columns / 2.0
        j = np.arange(self.grid.rows + 1) - self.grid.rows / 2.0
        xy = (self.grid_centre_xy + (i[None, :, None] * self.column_axis + j[:, None, None] * self.row_axis)
              * self.cell_size)
        z = np.full(xy.shape[:2] + (1,), self.table_top_z + self.line_thickness)
        return np.concatenate([xy, z], axis=2)

    def cell_centre_xy(self, cell: Cell) -> np.ndarray:
        """Centre of ``cell`` on the table, in the base frame (x, y)."""
        self.grid.require(cell)
        offset_x = (cell.x - (self.grid.columns - 1) / 2.0) * self.cell_size
        offset_y = (cell.y - (self.grid.rows - 1) / 2.0) * self.cell_size
        return self.grid_centre_xy + offset_x * self.column_axis + offset_y * self.row_axis

    def puck_rest_position(self, cell: Cell) -> np.ndarray:
        """Where the puck's centre rests when it lies in ``cell``."""
        x, y = self.cell_centre_xy(cell)
        return np.array([x, y, self.table_top_z + self.puck_height / 2.0])

    def nearest_cell(self, xy) -> tuple[Cell, float]:
        """The cell whose centre is nearest to ``xy`` (base frame) and the distance to it.

        The returned cell may lie off the grid if ``xy`` does.
        """
        rel = np.asarray(xy, dtype=float)[:2] - self.grid_centre_xy
        gx = rel @ self.column_axis / self.cell_size + (self.grid.columns - 1) / 2.0
        gy = rel @ self.row_axis / self.cell_size + (self.grid.rows - 1) / 2.0
        cell = Cell(int(round(gx)), int(round(gy)))
        distance = math.hypot(gx - cell.x, gy - cell.y) * self.cell_size
        return cell, distance

    def grid_image_corners(self) -> np.ndarray:
        """Pixel positions of the grid's outer corners, in the order of ``grid_corners_xy``
        (bottom-left, bottom-right, top-right, top-left as the camera sees it)."""
        corners = np.column_stack([self.grid_corners_xy(), np.full(4, self.table_top_z)])
        return self.camera.project(corners)

    def table_top_corners(self) -> np.ndarray:
        """The table top's four corners (4 x 3, base frame), in order around it."""
        half = self.table_size_xy / 2.0
        c = self.table_centre_xy
        xy = np.array([c + [-half[0], -half[1]], c + [half[0], -half[1]], c + [half[0], half[1]], c + [-half[0], half[1]]])
        return np.column_stack([xy, np.full(4, self.table_top_z)])

    def grid_corners_xy(self) -> np.ndarray:
        """The four outer corners of the grid (base frame), for crops and calibration."""
        half_w = self.grid.columns * self.cell_size / 2.0
        half_h = self.grid.rows * self.cell_size / 2.0
        c, u, v = self.grid_centre_xy, self.column_axis, self.row_axis
        return np.array(
            [c - half_w * u - half_h * v, c + half_w * u - half_h * v,
             c + half_w * u + half_h * v, c - half_w * u + half_h * v]
        )


def read_toml(path: str | Path, what: str) -> dict:
    """The TOML file ``path`` (a ``what`` file, for the errors): FileNotFoundError or ValueError naming it."""
    path = Path(path)
    try:
        return tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise FileNotFoundError(f"{what} file not found: {path}") from None
    except tomllib.TOMLDecodeError as error:
        raise ValueError(f"{what} file {path} is not valid TOML: {error}") from None


def load_workspace(path: str | Path = DEFAULT_WORKSPACE_FILE) -> Workspace:
    path = Path(path)
    raw = read_toml(path, "workspace")
    try:
        g, t, p, c = raw["grid"], raw["table"], raw["puck"], raw["camera"]
        camera = CameraConfig(
            width=int(c["width"]),
            height=int(c["height"]),
            fovy_deg=float(c["fovy_deg"]),
            position=_vec(c["position_m"], 3, "camera.position_m"),
            xyaxes=_vec(c["xyaxes"], 6, "camera.xyaxes"),
        )
        workspace = Workspace(
            grid=GRID,
            cell_size=float(g["cell_size_m"]),
            grid_centre_xy=_vec(g["centre_xy_m"], 2, "grid.centre_xy_m"),
            line_width=float(g["line_width_m"]),
            line_rgba=_vec(g["line_rgba"], 4, "grid.line_rgba"),
            table_top_z=float(t["top_z_m"]),
            table_size_xy=_vec(t["size_xy_m"], 2, "table.size_xy_m"),
            table_centre_xy=_vec(t["centre_xy_m"], 2, "table.centre_xy_m"),
            table_thickness=float(t["thickness_m"]),
            table_rgba=_vec(t["rgba"], 4, "table.rgba"),
            puck_diameter=float(p["diameter_m"]),
            puck_height=float(p["height_m"]),
            puck_mass=float(p["mass_kg"]),
            puck_rgba=_vec(p["rgba"], 4, "puck.rgba"),
            camera=camera,
            human=dict(raw["human"]),
            floor_z=float(raw["floor"]["z_m"]),
        )
    except KeyError as error:
        raise ValueError(f"workspace file {path} lacks the entry {error}") from None
    if workspace.cell_size <= 0 or workspace.puck_diameter <= 0:
        raise ValueError(f"workspace file {path}: sizes must be positive")
    if camera.width <= 0 or camera.height <= 0 or not 1.0 < camera.fovy_deg < 170.0:
        raise ValueError(f"workspace file {path}: camera size or field of view out of range")
    return workspace
