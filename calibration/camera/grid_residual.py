"""How far the grid's painted lines lie from where a camera pose puts them: one view's check of the pose.

The grid is in every frame of the overhead camera. For a pose, points along every grid line
(between its crossings, where only this line's paint is) are projected into the camera's frame
once; in each view the image is sampled across the line at each point (a short profile along
the line's normal) and the paint's offset from the projected point is found as the centre of the
profile's bright peak. The residual is the median size of those offsets, taken separately over
the horizontal and the vertical lines (a shift moves only one set) and combined: a moved or
turned camera shows in it, pixel noise and a few odd samples do not.

A sample is left out where anything may hide the line: a pixel of ``excluded`` (the arm's
silhouette) anywhere on its profile, a profile near the puck's cell, a profile whose ends are not the empty
table's colour (a hand, a sleeve), or a profile that is no narrow bright peak on an even table. A profile spans less
than half a cell, so an offset of more than that reads as a smaller one of the next line; a move
of about a whole cell shows instead in the samples one cell past the grid's outer lines, where
there is no paint unless the grid moved (``paint_beyond_share``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lfp_baxter.calibration.camera.camera_info import CameraInfo
from lfp_baxter.calibration.camera.camera_pose import CameraPose, project
from lfp_baxter.core.grid import Cell

SAMPLES_PER_SEGMENT = 1  # points on each line between two crossings
PROFILE_HALF_PX = 10  # a profile runs this far either side of the line: under half a cell
MIN_PAINT_CONTRAST = 24.0  # grey levels (darkest channel) a line's paint stands above the table
MIN_SAMPLES = 12  # per direction, for a residual at all
# the table's colour (as shares of its brightness, which a change of light keeps) by more than
# this at a profile's end: something lies on the table there
MAX_TABLE_CHROMA_CHANGE = 0.04


@dataclass(frozen=True)
class GridResidual:
    """One view's check: ``residual_px`` (None: too few samples measured), the median offsets of the
    horizontal and the vertical lines' paint, and how many samples of each were measured."""

    residual_px: float | None
    horizontal_px: float | None
    vertical_px: float | None
    measured: tuple[int, int]  # (horizontal, vertical) samples where the paint was found
    unhidden: int  # samples nothing hid: where the paint should have been found
    beyond: tuple[int, int] = (0, 0)  # one cell past the outer lines: (samples with paint, samples unhidden)

    @property
    def paint_beyond_share(self) -> float:
        """Of the unhidden samples one cell past the grid's outer lines, the share with paint
        (none where the grid is where the pose puts it: some, a grid moved by about a cell)."""
        return self.beyond[0] / self.beyond[1] if self.beyond[1] else 0.0

    @property
    def found_share(self) -> float:
        """Of the samples nothing hid, the share where the paint was found (low: the lines moved)."""
        return sum(self.measured) / self.unhidden if self.unhidden else 0.0

    def as_dict(self) -> dict:
        return {"residual_px": self.residual_px, "horizontal_px": self.horizontal_px,
                "vertical_px": self.vertical_px, "measured": list(self.measured), "unhidden": self.unhidden,
                "beyond": list(self.beyond)}


class GridLineSampler:
    """The grid's lines as ``pose`` puts them in ``info``'s frames, and their paint's residual there."""

    def __init__(self, info: CameraInfo, pose: CameraPose, workspace, background: np.ndarray) -> None:
        """``background``: the empty scene as this pose's camera sees it (its frames' geometry)."""
        crossings = np.asarray(workspace.grid_line_intersections(), dtype=float)  # (rows + 1, columns + 1, 3)
        fractions = (np.arange(SAMPLES_PER_SEGMENT) + 0.5) / SAMPLES_PER_SEGMENT
        # one cell beyond the outer lines, where no line is: paint there is the grid moved by a cell
        beyond = np.stack([2 * crossings[0] - crossings[1], 2 * crossings[-1] - crossings[-2]])
        beyond_columns = np.stack([2 * crossings[:, 0] - crossings[:, 1], 2 * crossings[:, -1] - crossings[:, -2]])
        groups = [_between(crossings, fractions), _between(crossings.transpose(1, 0, 2), fractions),
                  _between(beyond, fractions), _between(beyond_columns, fractions)]
        row_step, column_step = crossings[0, 1] - crossings[0, 0], crossings[1, 0] - crossings[0, 0]
        self.info, self.pose, self.workspace = info, pose, workspace
        points = np.vstack(groups)
        group = np.concatenate([np.full(len(g), k) for k, g in enumerate(groups)])
        directions = np.where((group % 2 == 0)[:, None], row_step, column_step)
        step = 0.2 * directions / np.linalg.norm(directions, axis=1, keepdims=True) * np.linalg.norm(
            crossings[0, 1] - crossings[0, 0])  # a fifth of a cell along the line
        uv = project(info, pose, points)
        tangent = project(info, pose, points + step) - project(info, pose, points - step)
        normal = np.column_stack([-tangent[:, 1], tangent[:, 0]]) / np.linalg.norm(tangent, axis=1, keepdims=True)
        offsets = np.arange(-PROFILE_HALF_PX, PROFILE_HALF_PX + 1, dtype=float)
        positions = uv[:, None, :] + offsets[None, :, None] * normal[:, None, :]  # (n, k, 2)
        inside = np.all((positions >= 0) & (positions <= [info.width - 1.001, info.height - 1.001]), axis=(1, 2))
        self._offsets = offsets.astype(np.float32)
        positions = positions[inside]
        group = group[inside]
        # each sample's place in cells (cell (0, 0)'s centre at 0, 0), and a profile's reach in cells
        relative = points[inside, :2] - workspace.grid_centre_xy
        self._grid_xy = np.column_stack([relative @ workspace.column_axis / workspace.cell_size,
                                         relative @ workspace.row_axis / workspace.cell_size])
        self._grid_xy += [(workspace.grid.columns - 1) / 2.0, (workspace.grid.rows - 1) / 2.0]
        cell_px = np.linalg.norm(tangent, axis=1).mean() / 0.4  # the tangent spans two fifths of a cell
        self._reach = (PROFILE_HALF_PX + 3) / cell_px
        self._horizontal, self._vertical, self._beyond = group == 0, group == 1, group >= 2
        corner = np.floor(positions).astype(np.int64)
        u0, v0 = corner[..., 0], corner[..., 1]
        self._corners = np.stack([(v0 + dv) * info.width + u0 + du for dv in (0, 1) for du in (0, 1)])
        fraction = positions - corner
        self._fu, self._fv = fraction[..., 0].astype(np.float32), fraction[..., 1].astype(np.float32)
        nearest = np.rint(positions).astype(np.int64)
        self._nearest = nearest[..., 1] * info.width + nearest[..., 0]
        self._ends = self._nearest[:, [0, 1, 2, -3, -2, -1]]
        if background.shape != (info.height, info.width, 3) or background.dtype != np.uint8:
            raise ValueError(f"the background must be a {info.height} x {info.width} x 3 uint8 image, got "
                             f"{background.shape} {background.dtype}")
        self._table_chroma = self._chroma(background)

    @property
    def samples(self) -> int:
        """Samples on the grid's lines (those one cell past them not counted)."""
        return int(np.count_nonzero(~self._beyond))

    def near_cell(self, cell: Cell) -> np.ndarray:
        """Which samples' profiles come within a few pixels of ``cell`` (where the puck may lie)."""
        return np.all(np.abs(self._grid_xy - [cell.x, cell.y]) <= 0.5 + self._reach, axis=1)

    def measure(self, image: np.ndarray, excluded: np.ndarray | None = None, left_out: np.ndarray | None = None
                ) -> GridResidual:
        """The paint's residual in ``image`` (the camera's frame, H x W x 3 uint8), leaving out the
        samples whose profile touches a pixel of ``excluded`` (H x W bool) and those ``left_out``
        says (a bool per sample, e.g. ``near_cell``'s)."""
        info = self.info
        if image.shape != (info.height, info.width, 3) or image.dtype != np.uint8:
            raise ValueError(f"expected a {info.height} x {info.width} x 3 uint8 camera frame, got "
                             f"{image.shape} {image.dtype}")
        fu, fv = self._fu, self._fv
        # the darkest channel (white paint is bright in all three), interpolated between pixels
        rgb = image.reshape(-1, 3).take(self._corners, axis=0)  # (4, n, k, 3)
        c = np.minimum(np.minimum(rgb[..., 0], rgb[..., 1]), rgb[..., 2]).astype(np.float32)
        top = c[0] + (c[1] - c[0]) * fu
        profiles = top + (c[2] + (c[3] - c[2]) * fu - top) * fv  # (n, k)
        table = np.minimum(profiles[:, :3].mean(axis=1), profiles[:, -3:].mean(axis=1))
        peak = profiles.max(axis=1)
        contrast = peak - table
        ends = np.maximum(profiles[:, :3].max(axis=1), profiles[:, -3:].max(axis=1))
        # a narrow bright peak on an even table: not a step (a hand's edge) nor a flat surface
        good = (contrast >= MIN_PAINT_CONTRAST) & (ends - table < contrast / 3)
        # the table at the profile's ends is not the empty table's colour: something lies on it
        hidden = np.abs(self._chroma(image) - self._table_chroma).max(axis=(1, 2)) > MAX_TABLE_CHROMA_CHANGE
        if excluded is not None:
            if excluded.shape != (info.height, info.width):
                raise ValueError(f"the excluded mask must be {info.height} x {info.width}, got {excluded.shape}")
            hidden |= excluded.reshape(-1).take(self._nearest).any(axis=1)
        weights = np.clip(profiles - (table + contrast / 2)[:, None], 0, None)
        total = weights.sum(axis=1)
        if left_out is not None:
            hidden |= left_out
        good &= (total > 0) & ~hidden
        offset = (weights @ self._offsets) / np.where(total > 0, total, 1.0)
        horizontal = np.abs(offset[good & self._horizontal])
        vertical = np.abs(offset[good & self._vertical])
        counts = (len(horizontal), len(vertical))
        lines = ~self._beyond
        seen = int(np.count_nonzero(~hidden & lines))
        beyond = (int(np.count_nonzero(good & self._beyond)), int(np.count_nonzero(~hidden & self._beyond)))
        if min(counts) < MIN_SAMPLES:
            return GridResidual(None, None, None, counts, seen, beyond)
        dv, du = float(np.median(horizontal)), float(np.median(vertical))
        return GridResidual(float(np.hypot(dv, du)), dv, du, counts, seen, beyond)

    def _chroma(self, image: np.ndarray) -> np.ndarray:
        """(n, 2, 3): the colour, as shares of its brightness, at each profile's two ends (3 pixels each)."""
        rgb = image.reshape(-1, 3).take(self._ends, axis=0).astype(np.float32).reshape(-1, 2, 3, 3).sum(axis=2)
        return rgb / np.maximum(rgb.sum(axis=-1, keepdims=True), 1.0)


def _between(crossings: np.ndarray, fractions: np.ndarray) -> np.ndarray:
    """Points on each line of ``crossings[j]`` (its crossings in order), between each two."""
    start, end = crossings[:, :-1], crossings[:, 1:]
    points = start[..., None, :] + fractions[:, None] * (end - start)[..., None, :]
    return points.reshape(-1, 3)
