"""The triangle fill: exactly the pixels whose centres lie inside, like a GPU's rasteriser."""

import numpy as np
import pytest

from lfp_baxter.calibration.perception.rasterize import fill_triangles


def _brute_force(triangles, h, w):
    """Every pixel centre tested against every triangle (barycentric signs, edges included)."""
    v, u = np.mgrid[0:h, 0:w]
    mask = np.zeros((h, w), dtype=bool)
    for a, b, c in np.asarray(triangles, dtype=float):
        def edge(p, q):
            return (q[0] - p[0]) * (v - p[1]) - (q[1] - p[1]) * (u - p[0])
        e = np.stack([edge(a, b), edge(b, c), edge(c, a)])
        area = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
        if area == 0:
            continue
        mask |= np.all(e >= -1e-9, axis=0) | np.all(e <= 1e-9, axis=0)
    return mask


def test_random_triangles_match_a_per_pixel_test():
    rng = np.random.default_rng(3)
    h, w = 48, 64
    # Big and tiny triangles, both windings, partly off the image.
    triangles = np.concatenate([rng.uniform(-10, 70, (30, 3, 2)),
                                rng.uniform(0, 60, (200, 1, 2)) + rng.normal(0, 1.5, (200, 3, 2))])
    got = fill_triangles(triangles, h, w)
    expected = _brute_force(triangles, h, w)
    # Pixel centres lying exactly on an edge may go either way in floating point.
    assert np.count_nonzero(got != expected) <= 3
    assert expected.sum() > 500


def test_a_square_covers_exactly_the_centres_inside_it():
    # Two triangles making the square [1.5, 5.5] x [2.5, 4.5]: centres 2..5 by 3..4.
    square = np.array([[[1.5, 2.5], [5.5, 2.5], [5.5, 4.5]], [[1.5, 2.5], [5.5, 4.5], [1.5, 4.5]]])
    mask = fill_triangles(square, 8, 8)
    expected = np.zeros((8, 8), dtype=bool)
    expected[3:5, 2:6] = True
    np.testing.assert_array_equal(mask, expected)


def test_triangles_off_the_image_or_degenerate_cover_nothing():
    off = np.array([[[-30.0, -30.0], [-5.0, -30.0], [-5.0, -2.0]], [[100.0, 5.0], [120.0, 5.0], [110.0, 9.0]]])
    flat = np.array([[[0.0, 3.0], [5.0, 3.0], [9.0, 3.0]]])  # zero height along a row of centres
    assert not fill_triangles(np.concatenate([off]), 10, 10).any()
    assert not fill_triangles(flat, 10, 10).any()
    assert not fill_triangles(np.zeros((0, 3, 2)), 10, 10).any()


def test_the_mask_is_added_to_out():
    out = np.zeros((6, 6), dtype=bool)
    out[0, 0] = True
    fill_triangles(np.array([[[2.0, 2.0], [4.0, 2.0], [4.0, 4.0]]]), 6, 6, out=out)
    assert out[0, 0] and out[3, 3] and out.sum() == 1 + 6


def test_bad_shapes_are_refused():
    with pytest.raises(ValueError, match=r"\(N, 3, 2\)"):
        fill_triangles(np.zeros((4, 2)), 10, 10)
    with pytest.raises(ValueError, match="out must be 10 x 10"):
        fill_triangles(np.zeros((1, 3, 2)), 10, 10, out=np.zeros((5, 5), dtype=bool))
