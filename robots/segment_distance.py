"""Distances between line segments, and from a segment down to a horizontal rectangle, vectorised
over any leading shape: what capsule clearances are made of (a capsule's clearance is the
distance of its axis segment less its radius). Pure numpy."""

from __future__ import annotations

import numpy as np

__all__ = ["segment_distances", "segment_height_over_rectangle"]

_TINY = 1e-12


def segment_distances(a1, b1, a2, b2) -> np.ndarray:
    """The shortest distance between segments a1-b1 and a2-b2 (arrays ... x 3, broadcast
    together): ``...``. The closest-points method of Ericson, Real-Time Collision Detection §5.1.9,
    with its degenerate cases (a segment that is a point, parallel segments)."""
    a1, b1, a2, b2 = (np.asarray(v, dtype=float) for v in (a1, b1, a2, b2))
    d1, d2, r = b1 - a1, b2 - a2, a1 - a2
    a = np.einsum("...i,...i", d1, d1)
    e = np.einsum("...i,...i", d2, d2)
    f = np.einsum("...i,...i", d2, r)
    c = np.einsum("...i,...i", d1, r)
    b = np.einsum("...i,...i", d1, d2)
    a, b, c, e, f = np.broadcast_arrays(a, b, c, e, f)
    point1, point2 = a <= _TINY, e <= _TINY
    a_safe, e_safe = np.where(point1, 1.0, a), np.where(point2, 1.0, e)
    denominator = a * e - b * b
    parallel = denominator <= _TINY * np.maximum(a * e, _TINY)
    # the closest points of the two lines (parallel: any s, take 0), s clamped to the first segment
    s = np.where(parallel, 0.0, np.clip((b * f - c * e) / np.where(parallel, 1.0, denominator), 0, 1))
    t = (b * s + f) / e_safe
    # t outside the second segment: clamp it and take the s nearest that end
    s = np.where(t < 0, np.clip(-c / a_safe, 0, 1), np.where(t > 1, np.clip((b - c) / a_safe, 0, 1), s))
    t = np.clip(t, 0, 1)
    # a segment that is a point: the other's point nearest it
    s = np.where(point2, np.clip(-c / a_safe, 0, 1), s)
    t = np.where(point2, 0.0, t)
    s = np.where(point1, 0.0, s)
    t = np.where(point1, np.where(point2, 0.0, np.clip(f / e_safe, 0, 1)), t)
    gap = (a1 + s[..., None] * d1) - (a2 + t[..., None] * d2)
    return np.sqrt(np.einsum("...i,...i", gap, gap))


def segment_height_over_rectangle(a, b, lower_xy, upper_xy, top_z: float) -> np.ndarray:
    """How far above the plane z = ``top_z`` the segment a-b (... x 3) passes where it lies over
    the rectangle ``lower_xy``..``upper_xy`` (... x 2, broadcast with the segments: its lowest
    point there, less top_z): negative
    where it dips below the plane over the rectangle; +inf where no part of it is over the
    rectangle. (Liang-Barsky clipping of the segment's xy to the rectangle: z is linear along it.)"""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    lower_xy, upper_xy = np.asarray(lower_xy, dtype=float), np.asarray(upper_xy, dtype=float)
    d = b - a
    enter = np.zeros(np.broadcast_shapes(a.shape, b.shape)[:-1])
    leave = np.ones_like(enter)
    for k in (0, 1):
        p, lo, hi = d[..., k], lower_xy[..., k] - a[..., k], upper_xy[..., k] - a[..., k]
        moving = np.abs(p) > _TINY
        safe = np.where(moving, p, 1.0)
        t_lo, t_hi = lo / safe, hi / safe
        first, last = np.minimum(t_lo, t_hi), np.maximum(t_lo, t_hi)
        enter = np.where(moving, np.maximum(enter, first), enter)
        leave = np.where(moving, np.minimum(leave, last), leave)
        outside = ~moving & ((lo > 0) | (hi < 0))  # parallel to this side and beyond it
        leave = np.where(outside, -1.0, leave)
    over = enter <= leave
    z_enter, z_leave = a[..., 2] + enter * d[..., 2], a[..., 2] + leave * d[..., 2]
    return np.where(over, np.minimum(z_enter, z_leave) - top_z, np.inf)
