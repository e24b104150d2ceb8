"""Capsules around points: what robots/collision_model_build.py encloses a robot's collision
geometry with. Exact enclosures (every point inside), as thin as a search over directions and cuts
finds them; scipy's hulls (the sim extra's, as trimesh's)."""

from __future__ import annotations

import numpy as np

__all__ = ["MAX_PIECES", "PIECE_GAIN", "along_axis_capsule", "convex_hull", "enclose", "hull_slab", "segment_distance"]

MAX_PIECES = 2  # capsules per link at most (a third never paid on the catalogue's meshes)
PIECE_GAIN = 0.85  # one more piece only where it leaves at most this much of the volume
CUT_STEPS = {2: 20, 3: 10}  # a link is cut at multiples of 1/steps of its length
AXIS_STEPS = 41  # the lengths a band's capsule is tried at
SEED = 0


def segment_distance(points: np.ndarray, a, b) -> np.ndarray:
    a, b = np.asarray(a, float), np.asarray(b, float)
    s = np.clip((points - a) @ (b - a) / max(float((b - a) @ (b - a)), 1e-12), 0.0, 1.0)
    return np.linalg.norm(points - (a + s[:, None] * (b - a)), axis=1)


def convex_hull(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The convex hull of ``points``: its vertices and its edges (index pairs)."""
    from scipy.spatial import ConvexHull  # the sim extra's (trimesh's hulls)

    hull = ConvexHull(points)
    edges = np.unique(np.sort(np.concatenate([hull.simplices[:, [0, 1]], hull.simplices[:, [1, 2]],
                                              hull.simplices[:, [0, 2]]]), axis=1), axis=0)
    return points, edges


def hull_slab(hull: tuple[np.ndarray, np.ndarray], axis: np.ndarray, low: float, high: float) -> np.ndarray:
    """The vertices of the hull cut to ``low <= points . axis <= high``: the hull's vertices
    there and where its edges cross the two planes (a convex capsule enclosing these encloses
    the cut hull)."""
    points, edges = hull
    along = points @ axis
    found = [points[(along >= low) & (along <= high)]]
    p, q = points[edges[:, 0]], points[edges[:, 1]]
    ap, aq = along[edges[:, 0]], along[edges[:, 1]]
    for plane in (low, high):
        crossing = (ap - plane) * (aq - plane) < 0
        s = (plane - ap[crossing]) / (aq[crossing] - ap[crossing])
        found.append(p[crossing] + s[:, None] * (q[crossing] - p[crossing]))
    return np.vstack(found)


def _smallest_circle(points: np.ndarray) -> tuple[np.ndarray, float]:
    """The smallest circle around 2-D ``points``: Welzl's incremental algorithm on a core set
    (the extreme points in 8 directions), grown by the farthest point left outside until none
    is (exact, and fast on meshes of thousands of vertices)."""
    directions = np.array([[np.cos(a), np.sin(a)] for a in np.arange(8) * np.pi / 4])
    core = list(np.unique(np.argmax(points @ directions.T, axis=0)))
    while True:
        centre, radius = _welzl(points[core])
        distance = np.linalg.norm(points - centre, axis=1)
        farthest = int(np.argmax(distance))
        if distance[farthest] <= radius * (1 + 1e-9) + 1e-12 or farthest in core:
            return centre, float(distance.max())
        core.append(farthest)


def _welzl(p: np.ndarray) -> tuple[np.ndarray, float]:
    """The smallest circle around the few 2-D points ``p`` (Welzl's incremental algorithm)."""
    def outside(k, centre, radius):
        return np.linalg.norm(p[k] - centre) > radius * (1 + 1e-12) + 1e-15

    centre, radius = p[0].copy(), 0.0
    for i in range(1, len(p)):
        if not outside(i, centre, radius):
            continue
        centre, radius = p[i].copy(), 0.0
        for j in range(i):
            if not outside(j, centre, radius):
                continue
            centre, radius = (p[i] + p[j]) / 2, float(np.linalg.norm(p[i] - p[j])) / 2
            for k in range(j):
                if outside(k, centre, radius):
                    centre = _circumcentre(p[i], p[j], p[k], centre)
                    radius = float(np.linalg.norm(p[i] - centre))
    return centre, radius


def _circumcentre(a, b, c, fallback):
    d = 2 * (a[0] * (b[1] - c[1]) + b[0] * (c[1] - a[1]) + c[0] * (a[1] - b[1]))
    if abs(d) < 1e-18:  # collinear: the circle on the farthest two
        pairs = [(a, b), (a, c), (b, c)]
        u, v = max(pairs, key=lambda uv: np.linalg.norm(uv[0] - uv[1]))
        return (u + v) / 2
    sa, sb, sc = a @ a, b @ b, c @ c
    return np.array([sa * (b[1] - c[1]) + sb * (c[1] - a[1]) + sc * (a[1] - b[1]),
                     sa * (c[0] - b[0]) + sb * (a[0] - c[0]) + sc * (b[0] - a[0])]) / d


def _capsule_along(points: np.ndarray, axis: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """The thinnest capsule along ``axis`` enclosing ``points``: its line through the centre of
    the smallest circle around the points seen along the axis, its segment as short as that
    radius allows."""
    axis = axis / np.linalg.norm(axis)
    u = np.cross(axis, [1.0, 0.0, 0.0] if abs(axis[0]) < 0.9 else [0.0, 1.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(axis, u)
    flat = np.stack([points @ u, points @ v], axis=1)
    centre, radius = _smallest_circle(flat)
    across = np.linalg.norm(flat - centre, axis=1)
    along = points @ axis
    reach = np.sqrt(np.maximum(radius ** 2 - across ** 2, 0.0))  # how far along the cap still covers a point
    low, high = float((along + reach).min()), float((along - reach).max())
    if low > high:
        low = high = (low + high) / 2
    line = centre[0] * u + centre[1] * v
    return line + low * axis, line + high * axis, radius


def _volume(capsules) -> float:
    return sum(np.pi * r * r * float(np.linalg.norm(b - a)) + 4 / 3 * np.pi * r ** 3 for a, b, r in capsules)


def _axes(points: np.ndarray) -> np.ndarray:
    """The directions a capsule is tried along: the points' principal axes and the frame's."""
    principal = np.linalg.svd(points - points.mean(axis=0), full_matrices=False)[2]
    return np.vstack([principal, np.eye(3)])


def _thinnest(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    return min((_capsule_along(points, axis) for axis in _axes(points)), key=lambda c: _volume([c]))


def _cuts(pieces: int) -> list[tuple[float, ...]]:
    """The cut positions tried for ``pieces`` pieces, as fractions of the length cut."""
    steps = CUT_STEPS[pieces]
    grid = [k / steps for k in range(1, steps)]
    if pieces == 2:
        return [(c,) for c in grid]
    return [(c, d) for c in grid for d in grid if d > c]


def enclose(points: np.ndarray, max_pieces: int = MAX_PIECES, gain: float = PIECE_GAIN) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """Capsules (a, b, radius) enclosing the convex hull of ``points`` (N x 3): the one of least
    volume along their principal axes or the frame's, its radius the farthest point from its
    axis; or the hull cut across one of those axes into 2..MAX_PIECES slabs (the cuts tried on
    a grid), a capsule each, where each more piece leaves at most PIECE_GAIN of the volume."""
    hull = convex_hull(points)
    points = hull[0][np.unique(hull[1])]
    best = [_thinnest(points)]
    for pieces in range(2, max_pieces + 1):
        found = None
        for axis in _axes(points):
            along = points @ axis
            low, length = along.min(), along.max() - along.min()
            for cuts in _cuts(pieces):
                edges = [low] + [low + c * length for c in cuts] + [low + length]
                split = [_thinnest(hull_slab(hull, axis, edges[k], edges[k + 1])) for k in range(pieces)]
                if found is None or _volume(split) < _volume(found):
                    found = split
        if _volume(found) > gain * _volume(best):
            break
        best = found
    return best


def along_axis_capsule(vertices: np.ndarray, axis) -> tuple[np.ndarray, np.ndarray, float]:
    """A capsule enclosing ``vertices``: on the given endpoints, or along ``axis`` ("x", "y",
    "z") through the middle of their bounding box, the length giving the smallest radius."""
    if not isinstance(axis, str):
        a, b = (np.array(v, dtype=float) for v in axis)
        return a, b, float(segment_distance(vertices, a, b).max())
    k = "xyz".index(axis)
    middle = (vertices.min(axis=0) + vertices.max(axis=0)) / 2
    half_extent = (vertices[:, k].max() - vertices[:, k].min()) / 2
    best = None
    for half in np.linspace(0.0, half_extent, AXIS_STEPS):
        a, b = middle.copy(), middle.copy()
        a[k] -= half
        b[k] += half
        radius = float(segment_distance(vertices, a, b).max())
        if best is None or radius < best[2] - 1e-12:
            best = (a, b, radius)
    return best
