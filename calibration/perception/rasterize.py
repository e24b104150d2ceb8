"""Filling projected triangles into a binary mask, vectorised over all triangles at once.

The rule is OpenGL's: a pixel is covered when its centre (integer coordinates, as in OpenCV)
lies inside a triangle. The union of many small triangles thus covers exactly the pixels a GPU
would colour for the same mesh, which makes the mask comparable with a rendered segmentation.

Scanline form: each triangle is cut into one span of pixel centres per image row it crosses, and
the spans are summed into a row-wise difference image, so the work grows with the triangles'
heights in pixels, not their areas (the ~80k overlapping triangles of Baxter's arm would
otherwise cost tens of millions of pixel tests). ``cv2.fillConvexPoly`` is no substitute: it
also fills pixels an edge merely touches, which grows every silhouette by about half a pixel.
"""

from __future__ import annotations

import numpy as np

_CHUNK_SPANS = 1_000_000  # row spans per pass: bounds the temporary arrays (~100 MB)


def fill_triangles(triangles_uv: np.ndarray, height: int, width: int, out: np.ndarray | None = None) -> np.ndarray:
    """Mark every pixel whose centre lies inside (or on the edge of) one of the triangles.

    ``triangles_uv``: (N, 3, 2) vertex pixel coordinates (u right, v down), either winding.
    Returns (or fills ``out``) a (height, width) bool mask.
    """
    mask = np.zeros((height, width), dtype=bool) if out is None else out
    tri = np.asarray(triangles_uv, dtype=np.float64)
    if tri.ndim != 3 or tri.shape[1:] != (3, 2):
        raise ValueError(f"triangles must be an (N, 3, 2) array, got shape {tri.shape}")
    if mask.shape != (height, width):
        raise ValueError(f"out must be {height} x {width}, got {mask.shape}")
    # Each triangle's vertices sorted top to bottom, as contiguous columns (fast to index).
    order = np.argsort(tri[:, :, 1], axis=1)
    us = np.ascontiguousarray(np.take_along_axis(tri[:, :, 0], order, axis=1).T)
    vs = np.ascontiguousarray(np.take_along_axis(tri[:, :, 1], order, axis=1).T)
    (u0, u1, u2), (v0, v1, v2) = us, vs
    # Zero-area triangles cover nothing (a GPU skips them too).
    finite = np.isfinite(u0 + u1 + u2 + v0 + v1 + v2) & ((u1 - u0) * (v2 - v0) != (v1 - v0) * (u2 - u0))
    v_first = np.maximum(np.ceil(v0), 0)
    v_last = np.minimum(np.floor(v2), height - 1)
    u_min, u_max = np.minimum(np.minimum(u0, u1), u2), np.maximum(np.maximum(u0, u1), u2)
    keep = finite & (v_last >= v_first) & (u_max >= 0) & (u_min <= width - 1)  # covers a row in view
    top, middle, bottom = (u0[keep], v0[keep]), (u1[keep], v1[keep]), (u2[keep], v2[keep])
    v_first = v_first[keep].astype(np.int64)
    rows = v_last[keep].astype(np.int64) - v_first + 1
    # Row-wise difference image: +1 where a span starts, -1 just after it ends.
    diff = np.zeros(height * (width + 1), dtype=np.int32)
    ends = np.cumsum(rows)
    start = 0
    while start < len(rows):
        done = ends[start - 1] if start else 0
        stop = max(int(np.searchsorted(ends, done + _CHUNK_SPANS, side="right")), start + 1)
        part = slice(start, stop)
        _add_spans(diff, *(c[part] for c in (*top, *middle, *bottom)), v_first[part], rows[part], width)
        start = stop
    mask |= np.cumsum(diff.reshape(height, width + 1), axis=1)[:, :width] > 0
    return mask


def _add_spans(diff, tx, ty, mx, my, bx, by, v_first, rows, width: int) -> None:
    """One span per row of each triangle (vertices top, middle, bottom): every row crosses the
    long edge (top -> bottom) and one short one (top -> middle above the middle vertex, middle ->
    bottom from it on)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        # Zero-height edges get slope 0: a row on a flat bottom then starts at the middle vertex.
        k_long = np.nan_to_num((bx - tx) / (by - ty), nan=0.0, posinf=0.0, neginf=0.0)
        k_upper = np.nan_to_num((mx - tx) / (my - ty), nan=0.0, posinf=0.0, neginf=0.0)
        k_lower = np.nan_to_num((bx - mx) / (by - my), nan=0.0, posinf=0.0, neginf=0.0)
    owner = np.repeat(np.arange(len(rows)), rows)
    v_int = v_first[owner] + (np.arange(len(owner)) - np.repeat(np.cumsum(rows) - rows, rows))
    v = v_int.astype(np.float64)
    x_long = tx[owner] + (v - ty[owner]) * k_long[owner]
    x_short = np.where(v < my[owner], tx[owner] + (v - ty[owner]) * k_upper[owner],
                       mx[owner] + (v - my[owner]) * k_lower[owner])
    u_start = np.maximum(np.ceil(np.minimum(x_long, x_short)), 0).astype(np.int64)
    u_end = np.minimum(np.floor(np.maximum(x_long, x_short)), width - 1).astype(np.int64)
    ok = u_end >= u_start
    row_start = v_int[ok] * (width + 1)
    size = len(diff)
    diff += np.bincount(row_start + u_start[ok], minlength=size).astype(np.int32)
    diff -= np.bincount(row_start + u_end[ok] + 1, minlength=size).astype(np.int32)
