"""robots/segment_distance.py against brute force: dense points along the segments."""

import numpy as np

from lfp_baxter.robots.segment_distance import segment_distances, segment_height_over_rectangle


def _dense(a, b, n=801):
    u = np.linspace(0.0, 1.0, n)[:, None]
    return a + u * (b - a)


def test_segment_distances_match_brute_force_including_degenerate_cases():
    rng = np.random.default_rng(0)
    a1, b1, a2, b2 = (rng.normal(0, 0.3, (300, 3)) for _ in range(4))
    b1[:20] = a1[:20]  # points
    b2[10:30] = a2[10:30]
    a2[40:60], b2[40:60] = a1[40:60] + [0, 0, 0.1], b1[40:60] + [0, 0, 0.1]  # parallel, 0.1 apart
    d = segment_distances(a1, b1, a2, b2)
    for n in range(300):
        p, q = _dense(a1[n], b1[n]), _dense(a2[n], b2[n])
        brute = np.linalg.norm(p[:, None] - q[None], axis=2).min()
        assert d[n] <= brute + 1e-12 and brute - d[n] < 2e-3, (n, d[n], brute)
    direction = (b1[40:60] - a1[40:60]) / np.linalg.norm(b1[40:60] - a1[40:60], axis=1, keepdims=True)
    perpendicular = np.linalg.norm(np.array([0, 0, 0.1]) - direction * (direction @ [0, 0, 0.1])[:, None], axis=1)
    np.testing.assert_allclose(d[40:60], perpendicular, atol=1e-12)  # parallel, overlapping: the lines' distance


def test_segment_distances_broadcast():
    d = segment_distances(np.zeros((5, 1, 3)), np.ones((5, 1, 3)), np.zeros((4, 3)) + [2, 0, 0], np.zeros((4, 3)) + [3, 0, 0])
    assert d.shape == (5, 4)


def test_height_over_a_rectangle():
    lower, upper = np.array([0.0, 0.0]), np.array([1.0, 1.0])
    cases = {  # segment -> lowest height over the rectangle
        ((0.5, 0.5, 0.2), (0.5, 0.5, 0.3)): 0.2,
        ((-1.0, 0.5, -0.5), (0.5, 0.5, 1.0)): 0.5,  # below the plane only outside the rectangle
        ((2.0, 2.0, -1.0), (3.0, 2.0, -1.0)): np.inf,  # never over it
        ((0.5, 2.0, -1.0), (0.5, 1.5, -1.0)): np.inf,  # parallel to a side, beyond it
        ((0.2, 0.2, 0.5), (0.8, 0.8, -0.1)): -0.1,
    }
    a = np.array([c[0] for c in cases])
    b = np.array([c[1] for c in cases])
    got = segment_height_over_rectangle(a, b, lower, upper, 0.0)
    np.testing.assert_allclose(got, list(cases.values()), atol=1e-12)
