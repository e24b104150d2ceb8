"""Fewer triangles for the same outline: vertex clustering with quadric-placed vertices.

A robot's CAD meshes carry far more triangles than its image needs (the SO-101's ~400k, most of
them fillets and screw holes a few pixels wide), and every triangle costs the silhouette
(``lfp_baxter.calibration.perception.robot_silhouette``) its share of each mask. The vertices are
snapped to a grid of ``cell_m`` cubes and each cube's vertices merged into one; the triangles
whose corners fall into fewer than three cubes vanish. Where the merged vertex goes decides how
far the surface moves: not the cube's mean (which sinks into every convex edge and corner, and
would uncover a rim of arm pixels all along the outline) but the point nearest, in the least
squares sense, to the planes of the original faces around it (Lindstrom's out-of-core
simplification: each face's plane quadric, weighted by its area, summed per cube). Flat faces
stay where they were, and so do edges and corners between them; only curved surfaces move, by
less than the cube's size.

``simplified_mesh`` caches its result on disk (``lfp_baxter.robots.cache``), keyed by the mesh
file's contents, the cell and this module's method version, so a mesh is simplified once per
machine. Only numpy: the mesh is read by the caller.
"""

from __future__ import annotations

import hashlib
import io
from pathlib import Path

import numpy as np

from lfp_baxter.core.atomic_files import write_bytes_atomic
from lfp_baxter.robots.cache import cache_dir

__all__ = ["METHOD_VERSION", "SIMPLIFIED_MESH_FOLDER", "cluster_vertices", "simplified_mesh"]

SIMPLIFIED_MESH_FOLDER = "simplified_meshes"  # below the cache folder
METHOD_VERSION = "1"  # bump when the method changes: cached results made by another are not read
# Singular values of a cube's quadric below this share of its largest are a direction the faces
# do not pin down (along a flat face, along an edge): there the vertex stays at the cube's mean.
_RANK_SHARE = 1e-3


def cluster_vertices(vertices: np.ndarray, faces: np.ndarray, cell_m: float) -> tuple[np.ndarray, np.ndarray]:
    """The mesh (``vertices`` (n, 3), ``faces`` (m, 3), either winding kept) with its vertices
    merged within cubes of ``cell_m``: (vertices, faces) of the simplified mesh."""
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    if vertices.ndim != 2 or vertices.shape[1] != 3 or faces.ndim != 2 or faces.shape[1] != 3:
        raise ValueError(f"expected (n, 3) vertices and (m, 3) faces, got {vertices.shape} and {faces.shape}")
    if not (np.isfinite(cell_m) and cell_m > 0):
        raise ValueError(f"the clustering cell must be a length > 0 in metres, got {cell_m!r}")
    if len(faces) and (faces.min() < 0 or faces.max() >= len(vertices)):
        raise ValueError(f"faces index vertices 0..{len(vertices) - 1}, got {faces.min()}..{faces.max()}")
    if not len(faces):
        return vertices[:0], faces
    _, cluster = np.unique(np.floor(vertices / cell_m).astype(np.int64), axis=0, return_inverse=True)
    cluster = cluster.ravel()
    count = int(cluster.max()) + 1
    members = np.bincount(cluster, minlength=count)[:, None]
    mean = np.column_stack([np.bincount(cluster, weights=vertices[:, k], minlength=count) for k in range(3)])
    mean /= np.maximum(members, 1)
    merged = _quadric_points(vertices, faces, cluster, count, mean, cell_m)
    new_faces = cluster[faces]
    keep = (new_faces[:, 0] != new_faces[:, 1]) & (new_faces[:, 1] != new_faces[:, 2]) \
        & (new_faces[:, 0] != new_faces[:, 2])
    new_faces = new_faces[keep]
    # The same triangle made twice (with the same winding) draws nothing more: once is enough.
    first = np.argmin(new_faces, axis=1)
    rolled = np.stack([new_faces[np.arange(len(new_faces)), (first + k) % 3] for k in range(3)], axis=1)
    _, unique = np.unique(rolled, axis=0, return_index=True)
    new_faces = new_faces[np.sort(unique)]
    # Only the vertices some triangle uses, renumbered.
    used, new_faces = np.unique(new_faces, return_inverse=True)
    return merged[used], new_faces.reshape(-1, 3)


def _quadric_points(vertices, faces, cluster, count, mean, cell_m) -> np.ndarray:
    """Each cube's point nearest to the planes of the faces touching it (area-weighted least
    squares), solved about the cube's mean so that directions no face pins stay at the mean."""
    a, b, c = (vertices[faces[:, k]] for k in range(3))
    cross = np.cross(b - a, c - a)
    double_area = np.linalg.norm(cross, axis=1)
    ok = double_area > 0
    normal = np.zeros_like(cross)
    normal[ok] = cross[ok] / double_area[ok, None]
    offset = np.einsum("ij,ij->i", normal, a)
    weight = 0.5 * double_area
    # Per face: A = w n n^T, r = w n d; the point x minimises sum w (n.x - d)^2, i.e. A x = r.
    outer = (weight[:, None, None] * normal[:, :, None] * normal[:, None, :]).reshape(-1, 9)
    rhs = weight[:, None] * normal * offset[:, None]
    quadric = np.zeros((count, 9))
    target = np.zeros((count, 3))
    for corner in range(3):  # a face's plane counts for every cube its corners lie in
        owner = cluster[faces[:, corner]]
        for k in range(9):
            quadric[:, k] += np.bincount(owner, weights=outer[:, k], minlength=count)
        for k in range(3):
            target[:, k] += np.bincount(owner, weights=rhs[:, k], minlength=count)
    quadric = quadric.reshape(count, 3, 3)
    u, s, vt = np.linalg.svd(quadric)
    inverse_s = np.where(s > _RANK_SHARE * s[:, :1], 1.0 / np.where(s > 0, s, 1.0), 0.0)
    residual = target - np.einsum("nij,nj->ni", quadric, mean)
    step = np.einsum("nji,nj,nkj,nk->ni", vt, inverse_s, u, residual)
    # A point far outside its cube is an ill-posed solve (nearly parallel planes): keep the mean.
    step[np.linalg.norm(step, axis=1) > cell_m] = 0.0
    return mean + step


def simplified_mesh(mesh_file: str | Path, cell_m: float, read_mesh) -> tuple[np.ndarray, np.ndarray]:
    """``mesh_file``'s mesh clustered at ``cell_m`` (``cluster_vertices``), from the cache when
    this file's contents were simplified at this cell before. ``read_mesh(path)`` gives the
    file's (vertices, faces) when it must be simplified."""
    mesh_file = Path(mesh_file)
    digest = hashlib.sha256(mesh_file.read_bytes()).hexdigest()[:16]
    cached = cache_dir() / SIMPLIFIED_MESH_FOLDER / f"{digest}-{cell_m * 1000:g}mm-v{METHOD_VERSION}.npz"
    if cached.is_file():
        try:
            with np.load(cached) as stored:
                return stored["vertices"], stored["faces"]
        except (OSError, ValueError, KeyError):
            pass  # unreadable (another version's, damaged): made again below
    vertices, faces = cluster_vertices(*read_mesh(mesh_file), cell_m)
    cached.parent.mkdir(parents=True, exist_ok=True)
    buffer = io.BytesIO()
    np.savez(buffer, vertices=vertices, faces=faces)
    write_bytes_atomic(cached, buffer.getvalue())
    return vertices, faces
