"""The image the networks see: the overhead image rectified to exactly the 15 x 9 grid.

One function for training and for the policy, so both see the same view. The grid's corners in
the camera image come from the camera description a driver gives (``describe()["camera"]``,
stored in every episode's manifest): the ideal camera model for now, the calibrated camera once
calibration lands. A camera moved a little and recalibrated thus gives the same view.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lfp_baxter.core.grid import GRID, Cell

_SUPERSAMPLE = 4  # warp at 4x the model resolution, then area-average: no aliasing of grid lines


@dataclass(frozen=True)
class GridView:
    """Maps an overhead RGB image (H x W x 3 uint8) to a float32 (3, height, width) array in [0, 1].

    ``corners_px``: the grid's outer corners in the camera image, bottom-left, bottom-right,
    top-right, top-left (as the camera sees it).
    """

    corners_px: tuple[tuple[float, float], ...]
    height: int
    width: int

    def __post_init__(self) -> None:
        corners = np.asarray(self.corners_px, dtype=float)
        if corners.shape != (4, 2) or not np.all(np.isfinite(corners)):
            raise ValueError(f"grid corners must be 4 finite (u, v) pairs, got {self.corners_px!r}")
        if self.height <= 0 or self.width <= 0:
            raise ValueError(f"view size must be positive, got {self.height} x {self.width}")
        object.__setattr__(self, "corners_px", tuple(map(tuple, corners.tolist())))
        import cv2  # here, not at import: the CLI (lfp bridge on a robot's workstation) imports this module

        big_h, big_w = self.height * _SUPERSAMPLE, self.width * _SUPERSAMPLE
        # Pixel-edge convention: the grid's outer edge maps onto the outer edge of the view.
        target = np.float32([[-0.5, big_h - 0.5], [big_w - 0.5, big_h - 0.5], [big_w - 0.5, -0.5], [-0.5, -0.5]])
        object.__setattr__(self, "_homography", cv2.getPerspectiveTransform(np.float32(corners), target))

    @classmethod
    def from_camera(cls, camera: dict, height: int, width: int) -> "GridView":
        try:
            corners = camera["grid_corners_px"]
        except (KeyError, TypeError):
            raise ValueError("the camera description has no 'grid_corners_px' to find the grid by") from None
        return cls(tuple(map(tuple, corners)), height, width)

    @property
    def cell_px(self) -> tuple[float, float]:
        return self.height / GRID.rows, self.width / GRID.columns

    def __call__(self, image: np.ndarray) -> np.ndarray:
        if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
            raise ValueError(f"expected an H x W x 3 uint8 image, got {image.shape} {image.dtype}")
        import cv2  # loaded once by __post_init__; this is a dictionary look-up

        big = cv2.warpPerspective(image, self._homography, (self.width * _SUPERSAMPLE, self.height * _SUPERSAMPLE),
                                  flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        small = cv2.resize(big, (self.width, self.height), interpolation=cv2.INTER_AREA)
        return np.ascontiguousarray(small.transpose(2, 0, 1), dtype=np.float32) / 255.0

    def many(self, images) -> np.ndarray:
        return np.stack([self(image) for image in images])


def cell_box(cell: Cell, height: int, width: int, margin: int) -> tuple[slice, slice]:
    """The view's rows and columns of ``cell`` and ``margin`` pixels around it (row 0: the top, y = 8)."""
    cell_h, cell_w = height / GRID.rows, width / GRID.columns
    top = GRID.rows - 1 - cell.y
    rows = slice(max(int(top * cell_h) - margin, 0), min(int((top + 1) * cell_h) + margin, height))
    columns = slice(max(int(cell.x * cell_w) - margin, 0), min(int((cell.x + 1) * cell_w) + margin, width))
    return rows, columns


def darkest_cell(view_image: np.ndarray) -> Cell:
    """The grid cell whose mean brightness is lowest in a view image (3, H, W) from ``GridView``:
    where the black puck lies. Row 0 of the grid is the view's bottom row."""
    if view_image.ndim != 3 or view_image.shape[0] != 3:
        raise ValueError(f"expected a (3, H, W) view image, got shape {view_image.shape}")
    _, h, w = view_image.shape
    if h % GRID.rows or w % GRID.columns:
        raise ValueError(f"a {h} x {w} view does not split into the grid's {GRID.rows} x {GRID.columns} cells")
    cells = view_image.mean(axis=0).reshape(GRID.rows, h // GRID.rows, GRID.columns, w // GRID.columns).mean(axis=(1, 3))
    row, column = np.unravel_index(int(np.argmin(cells)), cells.shape)
    return Cell(int(column), GRID.rows - 1 - int(row))
