"""Finding the grid's line intersections in an overhead image of the table, to sub-pixel accuracy.

The grid's lines are white on a darker table. Each line is found as a band of bright, colourless
pixels. Its centre is then measured column by column (horizontal lines) or row by row (vertical
lines) as the brightness-weighted mean, and a straight line is fitted through those centres; the
intersections of the fitted lines are the grid's corners, (columns + 1) x (rows + 1) of them.

This assumes an overhead camera that sees the grid roughly as the protocol defines it: x left to
right, y bottom to top, lines within about 10 degrees of the image axes, and no lens distortion
strong enough to bend a line by more than a pixel or so.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from lfp.grid import GRID, Grid


class GridNotFoundError(ValueError):
    """The image does not show the whole grid clearly enough to calibrate from; says what was found."""


@dataclass(frozen=True)
class GridIntersections:
    """Intersections of the grid's lines in the image: ``points[j, i]`` is where column line i
    (x = i, from the left) crosses row line j (y = j, from the bottom), in pixels (u, v)."""

    points: np.ndarray  # (rows + 1, columns + 1, 2)
    line_residual_px: float  # RMS distance of the measured line centres from their fitted lines


def _bright_line_mask(image: np.ndarray) -> np.ndarray:
    """Pixels that look like white paint: bright in every channel, little colour."""
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise ValueError(f"expected an H x W x 3 uint8 image, got {image.shape} {image.dtype}")
    lo, hi = image.min(axis=2).astype(np.int16), image.max(axis=2).astype(np.int16)
    background = np.median(lo)
    return ((lo > background + 0.5 * (255 - background)) & (hi - lo < 60)).astype(np.uint8)


def _line_bands(mask: np.ndarray, horizontal: bool, min_length: int) -> list[np.ndarray]:
    """Pixel coordinates (k x 2, (along, across)) of each line, crossing lines opened away."""
    kernel = np.ones((1, min_length) if horizontal else (min_length, 1), np.uint8)
    opened = cv2.morphologyEx(mask, cv2.MORPH_OPEN, kernel)
    count, labels = cv2.connectedComponents(opened, connectivity=8)
    bands = []
    for label in range(1, count):
        v, u = np.nonzero(labels == label)
        along, across = (u, v) if horizontal else (v, u)
        bands.append(np.column_stack([along, across]))
    return _merge_collinear(bands, tolerance=3.0)


def _merge_collinear(bands: list[np.ndarray], tolerance: float) -> list[np.ndarray]:
    """Pieces of one line (split where something hides it) joined by their mean offset across."""
    bands = sorted(bands, key=lambda b: b[:, 1].mean())
    merged: list[np.ndarray] = []
    for band in bands:
        if merged and abs(band[:, 1].mean() - merged[-1][:, 1].mean()) < tolerance:
            merged[-1] = np.vstack([merged[-1], band])
        else:
            merged.append(band)
    return merged


def _fit_centre_line(band: np.ndarray, brightness: np.ndarray, horizontal: bool) -> tuple[float, float, float]:
    """Fit ``across = a * along + b`` through the band's brightness-weighted centres; returns (a, b, rms)."""
    band = band[np.argsort(band[:, 0], kind="stable")]
    alongs, starts = np.unique(band[:, 0], return_index=True)
    lows = np.minimum.reduceat(band[:, 1], starts) - 2
    highs = np.maximum.reduceat(band[:, 1], starts) + 2
    limit = brightness.shape[0] if horizontal else brightness.shape[1]
    background = np.median(brightness)
    centres = []
    for along, lo, hi in zip(alongs, lows, highs):
        if hi - lo > 8:  # a crossing line widens the band here: its centre is not this line's
            continue
        offsets = np.arange(max(lo, 0), min(hi, limit - 1) + 1)
        values = brightness[offsets, along] if horizontal else brightness[along, offsets]
        weights = np.clip(values - background, 0, None)
        if weights.sum() > 0:
            centres.append((along, float((offsets * weights).sum() / weights.sum())))
    if len(centres) < 10:
        raise GridNotFoundError("a grid line is too short to fit")
    centres = np.asarray(centres, dtype=float)
    a, b = np.polyfit(centres[:, 0], centres[:, 1], 1)
    residual = centres[:, 1] - (a * centres[:, 0] + b)
    return float(a), float(b), float(np.sqrt(np.mean(residual**2)))


def detect_grid_intersections(image: np.ndarray, grid: Grid = GRID) -> GridIntersections:
    """The ``(rows + 1) x (columns + 1)`` line intersections of the grid in ``image``.

    Raises GridNotFoundError, naming how many lines it did find, unless it finds exactly the
    grid's ``rows + 1`` horizontal and ``columns + 1`` vertical lines.
    """
    mask = _bright_line_mask(image)
    brightness = image.min(axis=2).astype(float)
    min_length = max(15, min(image.shape[:2]) // 12)
    rows = _line_bands(mask, horizontal=True, min_length=min_length)
    columns = _line_bands(mask, horizontal=False, min_length=min_length)
    if len(rows) != grid.rows + 1 or len(columns) != grid.columns + 1:
        raise GridNotFoundError(
            f"found {len(rows)} horizontal and {len(columns)} vertical grid lines, expected "
            f"{grid.rows + 1} and {grid.columns + 1}: is the whole empty grid in view and lit?")
    row_lines = [_fit_centre_line(b, brightness, horizontal=True) for b in rows]  # top to bottom
    column_lines = [_fit_centre_line(b, brightness, horizontal=False) for b in columns]  # left to right
    points = np.zeros((grid.rows + 1, grid.columns + 1, 2))
    for k, (a_h, b_h, _) in enumerate(row_lines):
        j = grid.rows - k  # image rows run top to bottom; grid rows bottom to top
        for i, (a_v, b_v, _) in enumerate(column_lines):
            # v = a_h u + b_h and u = a_v v + b_v
            v = (a_h * b_v + b_h) / (1.0 - a_h * a_v)
            points[j, i] = (a_v * v + b_v, v)
    residuals = [r for *_, r in row_lines + column_lines]
    return GridIntersections(points, float(np.sqrt(np.mean(np.square(residuals)))))
