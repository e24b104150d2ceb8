"""robots/mesh_simplification.py: vertex clustering that keeps flat faces, edges and corners
where they were, and its on-disk cache keyed by the mesh file's contents."""

import numpy as np
import pytest
import trimesh

from lfp_baxter.robots.mesh_simplification import SIMPLIFIED_MESH_FOLDER, cluster_vertices, simplified_mesh


def _signed_volume(vertices, faces) -> float:
    a, b, c = (vertices[faces[:, k]] for k in range(3))
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def _fine_box(extents=(0.04, 0.03, 0.02), splits=4):
    box = trimesh.creation.box(extents=extents)
    for _ in range(splits):
        box = box.subdivide()
    return np.asarray(box.vertices), np.asarray(box.faces)


def test_a_finely_cut_box_keeps_its_faces_edges_and_corners():
    vertices, faces = _fine_box()
    merged, merged_faces = cluster_vertices(vertices, faces, 0.004)
    assert len(merged_faces) < len(faces) / 4
    half = np.array([0.02, 0.015, 0.01])
    # Every merged vertex on the box's surface: on one of its planes, inside the others.
    on_a_face = np.isclose(np.abs(merged), half, atol=1e-9).any(axis=1)
    assert on_a_face.all() and np.all(np.abs(merged) <= half + 1e-9)
    # The 8 corners themselves are still vertices (a mean would have pulled them in).
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * half
    assert np.min(np.linalg.norm(merged[None] - corners[:, None], axis=2), axis=1).max() < 1e-9
    assert _signed_volume(merged, merged_faces) == pytest.approx(0.04 * 0.03 * 0.02, rel=1e-6)


def test_a_sphere_moves_by_less_than_a_cell_and_still_faces_out():
    sphere = trimesh.creation.icosphere(subdivisions=5, radius=0.05)
    vertices, faces = np.asarray(sphere.vertices), np.asarray(sphere.faces)
    cell = 0.005
    merged, merged_faces = cluster_vertices(vertices, faces, cell)
    assert len(merged_faces) < len(faces) / 4
    radius = np.linalg.norm(merged, axis=1)
    assert np.abs(radius - 0.05).max() < cell / 4  # the planes' point stays near the surface
    volume = _signed_volume(merged, merged_faces)
    assert volume > 0 and volume == pytest.approx(4 / 3 * np.pi * 0.05**3, rel=0.02)


def test_every_face_is_kept_once_and_indexes_used_vertices():
    vertices, faces = _fine_box()
    merged, merged_faces = cluster_vertices(vertices, faces, 0.004)
    assert merged_faces.min() == 0 and merged_faces.max() == len(merged) - 1
    assert len(np.unique(merged_faces)) == len(merged)  # no vertex left unused
    assert np.all(merged_faces[:, 0] != merged_faces[:, 1]) and np.all(merged_faces[:, 1] != merged_faces[:, 2])
    rolled = {tuple(np.roll(f, -int(np.argmin(f)))) for f in merged_faces}
    assert len(rolled) == len(merged_faces)


def test_a_cell_finer_than_the_mesh_changes_nothing():
    vertices, faces = _fine_box(splits=0)
    merged, merged_faces = cluster_vertices(vertices, faces, 1e-4)
    assert len(merged_faces) == len(faces)
    assert sorted(map(tuple, np.round(merged, 12))) == sorted(map(tuple, np.round(vertices, 12)))


def test_a_mesh_without_faces_or_with_flat_ones_simplifies_to_what_can_be_drawn():
    vertices, faces = cluster_vertices(np.zeros((0, 3)), np.zeros((0, 3), dtype=int), 0.001)
    assert vertices.shape == (0, 3) and faces.shape == (0, 3)
    # A zero-area sliver (three points on a line) beside a real triangle: its plane is none, and
    # no vertex becomes NaN; in a coarse cell both collapse, in a fine one both stay.
    line = np.array([[0.0, 0.0, 0.0], [1e-4, 0.0, 0.0], [2e-4, 0.0, 0.0], [0.0, 1.0, 0.0]])
    vertices, faces = cluster_vertices(line, np.array([[0, 1, 2], [0, 1, 3]]), 0.01)
    assert np.all(np.isfinite(vertices)) and len(faces) == 0
    vertices, faces = cluster_vertices(line, np.array([[0, 1, 2], [0, 1, 3]]), 1e-5)
    assert np.all(np.isfinite(vertices)) and len(faces) == 2


@pytest.mark.parametrize("cell", [0.0, -0.001, float("nan"), float("inf")])
def test_a_cell_that_is_no_length_is_refused(cell):
    vertices, faces = _fine_box(splits=0)
    with pytest.raises(ValueError, match="clustering cell"):
        cluster_vertices(vertices, faces, cell)


def test_faces_that_index_no_vertex_are_refused():
    vertices, faces = _fine_box(splits=0)
    with pytest.raises(ValueError, match="faces index vertices"):
        cluster_vertices(vertices, faces + len(vertices), 0.001)
    with pytest.raises(ValueError, match=r"\(n, 3\) vertices"):
        cluster_vertices(vertices[:, :2], faces, 0.001)


def _write_box(path, extents):
    trimesh.creation.box(extents=extents).subdivide().export(path)


def test_a_mesh_is_simplified_once_and_read_back_from_the_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("LFP_CACHE_DIR", str(tmp_path / "cache"))
    mesh_file = tmp_path / "part.stl"
    _write_box(mesh_file, (0.04, 0.03, 0.02))
    reads = []

    def read_mesh(path):
        reads.append(path)
        mesh = trimesh.load(str(path), force="mesh")
        return np.asarray(mesh.vertices), np.asarray(mesh.faces)

    first = simplified_mesh(mesh_file, 0.004, read_mesh)
    again = simplified_mesh(mesh_file, 0.004, read_mesh)
    assert len(reads) == 1
    assert np.array_equal(first[0], again[0]) and np.array_equal(first[1], again[1])
    assert len(list((tmp_path / "cache" / SIMPLIFIED_MESH_FOLDER).iterdir())) == 1
    simplified_mesh(mesh_file, 0.002, read_mesh)  # another cell: simplified again, kept beside
    assert len(reads) == 2
    _write_box(mesh_file, (0.05, 0.03, 0.02))  # the file changed: its old result is not read
    changed = simplified_mesh(mesh_file, 0.004, read_mesh)
    assert len(reads) == 3 and changed[0][:, 0].max() == pytest.approx(0.025)


def test_a_damaged_cache_entry_is_made_again(tmp_path, monkeypatch):
    monkeypatch.setenv("LFP_CACHE_DIR", str(tmp_path / "cache"))
    mesh_file = tmp_path / "part.stl"
    _write_box(mesh_file, (0.04, 0.03, 0.02))

    def read_mesh(path):
        mesh = trimesh.load(str(path), force="mesh")
        return np.asarray(mesh.vertices), np.asarray(mesh.faces)

    made = simplified_mesh(mesh_file, 0.004, read_mesh)
    (entry,) = (tmp_path / "cache" / SIMPLIFIED_MESH_FOLDER).iterdir()
    entry.write_bytes(b"not an npz")
    again = simplified_mesh(mesh_file, 0.004, read_mesh)
    assert np.array_equal(made[1], again[1])
    with np.load(entry) as stored:  # written whole again
        assert np.array_equal(stored["faces"], made[1])
