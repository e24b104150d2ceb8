"""Finding the grid's line intersections in an overhead image of the table, to sub-pixel accuracy.

The grid's lines are thin white strips on a darker table. A pixel is taken for paint by its
contrast with the table right around it (a morphological top-hat of the image's darkest channel:
how much brighter it is than the table within a few line widths), so the test follows the light
and the table's shade instead of a fixed grey level, and wide bright areas (the floor beyond the
table, a sheet of paper, a lamp's bright spot) are no lines at all. Long thin bands of such pixels,
nearly horizontal or nearly vertical, are the candidate lines.

Of the candidates, the grid's lines are those that cross the candidates of the other direction
(a grid line crosses every line of the other set; a stray band, as the table's edge, crosses
none), and that are equally spaced, as the grid's lines are (within the perspective's slow change
of spacing). Each line's centre is then measured column by column (horizontal lines) or row by
row (vertical lines) as the contrast-weighted mean across it, between the outer lines of the other
set and away from the crossings, and a straight line is fitted through those centres; the
intersections of the fitted lines are the grid's corners, (columns + 1) x (rows + 1) of them.

This assumes an overhead camera that sees the grid roughly as the protocol defines it: x left to
right, y bottom to top, lines within about 10 degrees of the image axes, and no lens distortion
strong enough to bend a line by more than a pixel or so.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from lfp_baxter.core.grid import GRID, Grid


class GridNotFoundError(ValueError):
    """The image does not show the whole grid clearly enough to calibrate from; says what was found."""


@dataclass(frozen=True)
class GridIntersections:
    """Intersections of the grid's lines in the image: ``points[j, i]`` is where column line i
    (x = i, from the left) crosses row line j (y = j, from the bottom), in pixels (u, v)."""

    points: np.ndarray  # (rows + 1, columns + 1, 2)
    line_residual_px: float  # RMS distance of the measured line centres from their fitted lines


@dataclass(frozen=True)
class _Band:
    """A candidate line: its pixels (k x 2, (along, across)) and a straight fit across = a * along + b."""

    pixels: np.ndarray
    a: float
    b: float
    start: float  # extent along
    end: float
    thickness: float  # pixels per unit length

    def across(self, along):
        return self.a * along + self.b


def _contrast(image: np.ndarray, window: int) -> np.ndarray:
    """How much brighter each pixel is than the table around it (a top-hat of the darkest channel).

    The darkest channel: white paint is bright in every channel, a coloured surface is not.
    The opening's square window is wider than a line, so it erases lines (and their crossings)
    but keeps anything wider than itself: a broad bright area has no contrast inside it.
    """
    darkest = image.min(axis=2).astype(np.float32)
    kernel = cv2.getStructuringElement(cv2.MORPH_RECT, (window, window))
    return darkest - cv2.morphologyEx(darkest, cv2.MORPH_OPEN, kernel)


def _threshold(contrast: np.ndarray) -> float:
    """Otsu's split between the table's contrast (near zero, or its texture and noise) and the paint's."""
    levels = np.clip(contrast, 0, 255).astype(np.uint8)
    if levels.max() == 0:
        return 1.0  # nothing brighter than its surroundings anywhere
    threshold, _ = cv2.threshold(levels, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    return max(float(threshold), 1.0)


def _candidate_bands(contrast: np.ndarray, horizontal: bool, min_length: int, max_thickness: float) -> list[_Band]:
    """Long thin bands of bright pixels running nearly along the image's rows (or columns)."""
    # Averaged along the line first: noise breaks a thresholded line less, a line does not widen.
    smoothed = cv2.blur(contrast, (5, 1) if horizontal else (1, 5))
    mask = (smoothed > _threshold(smoothed)).astype(np.uint8)
    # Long runs along the line keep it and lose the crossing lines and short marks; the mask is
    # widened across first so that a line a few degrees off the image's axis still has such runs.
    widened = cv2.dilate(mask, np.ones((3, 1) if horizontal else (1, 3), np.uint8))
    run = max(15, min_length // 2)
    opened = cv2.morphologyEx(widened, cv2.MORPH_OPEN, np.ones((1, run) if horizontal else (run, 1), np.uint8))
    _, labels = cv2.connectedComponents(opened, connectivity=8)
    labels[mask == 0] = 0  # each band's own pixels, not the widening
    v, u = np.nonzero(labels)
    order = np.argsort(labels[v, u], kind="stable")
    v, u, label = v[order], u[order], labels[v, u][order]
    pixels = np.column_stack([u, v] if horizontal else [v, u])
    pieces = np.split(pixels, np.flatnonzero(np.diff(label)) + 1) if len(pixels) else []
    bands = _merge_collinear([_band(p) for p in pieces], tolerance=3.0)
    return [b for b in bands if b.end - b.start + 1 >= min_length and b.thickness <= max_thickness]


def _band(pixels: np.ndarray) -> _Band:
    along, across = pixels[:, 0].astype(float), pixels[:, 1].astype(float)
    if np.ptp(along) > 0:
        a, b = np.polyfit(along, across, 1)
    else:
        a, b = 0.0, float(across.mean())
    start, end = float(along.min()), float(along.max())
    return _Band(pixels, float(a), float(b), start, end, len(pixels) / (end - start + 1))


def _merge_collinear(pieces: list[_Band], tolerance: float) -> list[_Band]:
    """Pieces of one line (split where something hides it) joined: a piece whose pixels lie within
    ``tolerance`` of a longer piece's line, on average, is part of it."""
    merged: list[_Band] = []
    for piece in sorted(pieces, key=lambda p: p.start - p.end):  # longest first: the best fits
        for k, band in enumerate(merged):
            if np.abs(band.across(piece.pixels[:, 0]) - piece.pixels[:, 1]).mean() < tolerance:
                merged[k] = _band(np.vstack([band.pixels, piece.pixels]))
                break
        else:
            merged.append(piece)
    return merged


def _crossing(row: _Band, column: _Band) -> tuple[float, float]:
    """(u, v) where a horizontal band's line (v = a u + b) meets a vertical one's (u = a v + b)."""
    v = (row.a * column.b + row.b) / (1.0 - row.a * column.a)
    return column.a * v + column.b, v


def _crosses(row: _Band, column: _Band) -> bool:
    u, v = _crossing(row, column)
    # a line ends half a line width past the last line it crosses; the fits' ends are rough
    margin_u = 3.0 + column.thickness
    margin_v = 3.0 + row.thickness
    return (row.start - margin_u <= u <= row.end + margin_u) and (column.start - margin_v <= v <= column.end + margin_v)


def _mutually_crossing(rows: list[_Band], columns: list[_Band], at_least: int) -> tuple[list[_Band], list[_Band]]:
    """The bands of each direction that cross ``at_least`` of the other's remaining bands."""
    while True:
        crossed = np.array([[_crosses(r, c) for c in columns] for r in rows], dtype=bool).reshape(len(rows), len(columns))
        keep_rows, keep_columns = crossed.sum(axis=1) >= at_least, crossed.sum(axis=0) >= at_least
        if keep_rows.all() and keep_columns.all():
            return rows, columns
        rows = [r for r, keep in zip(rows, keep_rows) if keep]
        columns = [c for c, keep in zip(columns, keep_columns) if keep]


def _equally_spaced(offsets: np.ndarray) -> list[int]:
    """Indices (into the sorted ``offsets``) of the longest run of lines whose spacing is regular:
    each gap within 20% of the one the last two gaps predict (perspective changes the spacing
    smoothly, by far less than that from one gap to the next). Of runs as long, the most regular."""
    best, best_irregularity = [0] if len(offsets) else [], np.inf
    for first in range(len(offsets)):
        for second in range(first + 1, len(offsets)):
            gap = offsets[second] - offsets[first]
            if gap < 4:  # two pieces of one line, or lines too close to measure apart
                continue
            chain, gaps, ratio = [first, second], [gap], 1.0
            while True:
                predicted = offsets[chain[-1]] + gap * ratio
                distances = np.abs(offsets - predicted)
                nearest = int(np.argmin(distances))
                if distances[nearest] > 0.2 * gap or nearest <= chain[-1]:
                    break
                new_gap = offsets[nearest] - offsets[chain[-1]]
                ratio, gap = float(np.clip(new_gap / gap, 0.8, 1.25)), new_gap
                chain.append(nearest)
                gaps.append(gap)
            irregularity = float(np.abs(np.diff(gaps, n=2)).sum() / np.mean(gaps)) if len(gaps) > 2 else 0.0
            if len(chain) > len(best) or (len(chain) == len(best) and irregularity < best_irregularity):
                best, best_irregularity = chain, irregularity
    return best


def _select_lines(bands: list[_Band], others: list[_Band]) -> list[_Band]:
    """The longest equally spaced run of ``bands``, ordered by their offset across (top to
    bottom, or left to right), measured where the ``others`` are."""
    middle = float(np.median([(o.start + o.end) / 2 for o in others])) if others else 0.0
    bands = sorted(bands, key=lambda b: b.across(middle))
    return [bands[k] for k in _equally_spaced(np.array([b.across(middle) for b in bands]))]


def _fit_centre_line(band: _Band, contrast: np.ndarray, horizontal: bool, span: tuple[float, float],
                     crossings: np.ndarray) -> tuple[float, float, float]:
    """Fit ``across = a * along + b`` through the band's contrast-weighted centres, measured within
    ``span`` (along) and away from the ``crossings`` (along); returns (a, b, rms)."""
    pixels = band.pixels[np.argsort(band.pixels[:, 0], kind="stable")]
    alongs, starts = np.unique(pixels[:, 0], return_index=True)
    widths = np.maximum.reduceat(pixels[:, 1], starts) - np.minimum.reduceat(pixels[:, 1], starts) + 1
    width = float(np.median(widths))
    # where a crossing line, or something lying against this one, widens it: not this line's centre
    keep = (widths <= width + 2) & (alongs >= span[0]) & (alongs <= span[1])
    if crossings.size:
        keep &= np.abs(alongs[:, None] - crossings[None, :]).min(axis=1) > width + 2
    alongs = alongs[keep]
    if len(alongs) < 10:
        raise GridNotFoundError("a grid line is too short to fit")
    limit = contrast.shape[0] if horizontal else contrast.shape[1]
    steps = np.arange(-(int(np.ceil(width / 2)) + 2), int(np.ceil(width / 2)) + 3)
    a, b = band.a, band.b
    for _ in range(2):  # the window centred on the rough line, then on the measured one
        offsets = np.rint(a * alongs + b).astype(int)[:, None] + steps[None, :]
        inside = (offsets >= 0) & (offsets < limit)
        offsets = np.clip(offsets, 0, limit - 1)
        values = contrast[offsets, alongs[:, None]] if horizontal else contrast[alongs[:, None], offsets]
        # the table's own contrast (noise, texture: the top-hat is never below zero) taken off, as
        # measured at the window's ends, or it pulls the centres towards the window's middle
        level = np.median(values[:, [0, 1, -2, -1]])
        weights = np.where(inside, np.clip(values - level, 0, None), 0.0)
        total = weights.sum(axis=1)
        measured = total > 0
        if measured.sum() < 10:
            raise GridNotFoundError("a grid line is too faint to fit")
        centres = (offsets * weights).sum(axis=1)[measured] / total[measured]
        a, b = np.polyfit(alongs[measured], centres, 1)
    residual = centres - (a * alongs[measured] + b)
    return float(a), float(b), float(np.sqrt(np.mean(residual**2)))


def _describe(image: np.ndarray, rows: list[_Band], columns: list[_Band]) -> str:
    darkest = image.min(axis=2)
    return (f"{len(rows)} horizontal and {len(columns)} vertical bright bands seen; image median "
            f"{np.median(darkest):.0f}/255, {np.mean(image.max(axis=2) == 255):.0%} of it saturated")


def detect_grid_intersections(image: np.ndarray, grid: Grid = GRID) -> GridIntersections:
    """The ``(rows + 1) x (columns + 1)`` line intersections of the grid in ``image``.

    Raises GridNotFoundError, naming how many lines it did find (and what else it saw), unless it
    finds exactly the grid's ``rows + 1`` horizontal and ``columns + 1`` vertical lines.
    """
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise ValueError(f"expected an H x W x 3 uint8 image, got {image.shape} {image.dtype}")
    size = min(image.shape[:2])
    min_length = max(15, size // 12)
    window = max(7, size // 24) | 1  # wider than a line (blurred), narrower than most bright areas
    contrast = _contrast(image, window)
    candidate_rows = _candidate_bands(contrast, True, min_length, max_thickness=0.75 * window)
    candidate_columns = _candidate_bands(contrast, False, min_length, max_thickness=0.75 * window)
    rows, columns = _mutually_crossing(candidate_rows, candidate_columns, at_least=2)
    rows, columns = _select_lines(rows, columns), _select_lines(columns, rows)
    if len(rows) != grid.rows + 1 or len(columns) != grid.columns + 1:
        raise GridNotFoundError(
            f"found {len(rows)} horizontal and {len(columns)} vertical grid lines, expected "
            f"{grid.rows + 1} and {grid.columns + 1}: is the whole empty grid in view and lit? "
            f"({_describe(image, candidate_rows, candidate_columns)})")
    crossings = np.array([[_crossing(r, c) for c in columns] for r in rows])  # (rows, columns, (u, v))
    missing = sum(not _crosses(r, c) for r in rows for c in columns)
    if missing:
        raise GridNotFoundError(f"found {len(rows)} horizontal and {len(columns)} vertical lines, but {missing} "
                                "of their crossings are not on both lines: the lines do not form the grid")
    # measured between the outer lines of the other direction, a little past them
    u_span = (crossings[..., 0].min() - 2, crossings[..., 0].max() + 2)
    v_span = (crossings[..., 1].min() - 2, crossings[..., 1].max() + 2)
    row_lines = [_fit_centre_line(r, contrast, True, u_span, crossings[k, :, 0])
                 for k, r in enumerate(rows)]  # top to bottom
    column_lines = [_fit_centre_line(c, contrast, False, v_span, crossings[:, k, 1])
                    for k, c in enumerate(columns)]  # left to right
    points = np.zeros((grid.rows + 1, grid.columns + 1, 2))
    for k, (a_h, b_h, _) in enumerate(row_lines):
        j = grid.rows - k  # image rows run top to bottom; grid rows bottom to top
        for i, (a_v, b_v, _) in enumerate(column_lines):
            # v = a_h u + b_h and u = a_v v + b_v
            v = (a_h * b_v + b_h) / (1.0 - a_h * a_v)
            points[j, i] = (a_v * v + b_v, v)
    residuals = [r for *_, r in row_lines + column_lines]
    return GridIntersections(points, float(np.sqrt(np.mean(np.square(residuals)))))
