"""robots/human_arm.py: a chained three-segment arm whose hand rests on the puck."""

from __future__ import annotations

import numpy as np
import pytest

from lfp_baxter.core.grid import Cell
from lfp_baxter.robots.human_arm import SEGMENTS, human_arm_pose, quat_z_to
from lfp_baxter.robots.workspace import load_workspace

WS = load_workspace()
H = WS.human
LENGTHS = {"upper_arm": H["upper_arm_m"], "forearm": H["forearm_m"], "hand": H["hand_m"]}
PUCK_RADIUS = WS.puck_diameter / 2
CELLS = [Cell(0, 0), Cell(14, 0), Cell(0, 8), Cell(14, 8), Cell(7, 4)]


def pose_for(puck_centre, shoulder=H["shoulder_m"]):
    return human_arm_pose(shoulder, puck_centre, PUCK_RADIUS, WS.puck_height,
                          H["upper_arm_m"], H["forearm_m"], H["hand_m"])


def quat_to_matrix(q) -> np.ndarray:
    w, x, y, z = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


@pytest.mark.parametrize("cell", CELLS, ids=str)
def test_arm_holds_the_puck(cell):
    puck = WS.puck_rest_position(cell)
    segments = pose_for(puck)
    assert tuple(s.name for s in segments) == SEGMENTS
    upper, forearm, hand = segments
    for segment in segments:
        assert segment.length == pytest.approx(LENGTHS[segment.name], abs=1e-9)
        assert np.all(np.isfinite(segment.start)) and np.all(np.isfinite(segment.end))
    np.testing.assert_allclose(upper.start, H["shoulder_m"], atol=1e-12)
    np.testing.assert_allclose(upper.end, forearm.start, atol=1e-12)
    np.testing.assert_allclose(forearm.end, hand.start, atol=1e-12)
    tip = hand.end
    assert np.linalg.norm(tip[:2] - puck[:2]) < PUCK_RADIUS  # over the puck
    puck_top = puck[2] + WS.puck_height / 2
    assert 0.0 < tip[2] - puck_top < 0.03  # just above its top, not in it
    # The elbow bends out to the human's right (+y) and stays well above the table.
    mid = (upper.start + forearm.end) / 2
    assert upper.end[1] > mid[1] + 0.05
    assert upper.end[2] > WS.table_top_z + 0.05
    # Each segment's quaternion turns +z onto the segment.
    for segment in segments:
        direction = (segment.end - segment.start) / segment.length
        np.testing.assert_allclose(quat_to_matrix(segment.quat) @ [0, 0, 1], direction, atol=1e-9)


@pytest.mark.parametrize(
    "direction",
    [[0, 0, 1], [0, 0, -1], [1, 0, 0], [0, -2, 0], [1, 1, 1], [0.3, -0.2, -5.0], [1e-3, 0, -1], [-1, 2, 0.5]],
)
def test_quat_z_to_rotates_z_onto_the_direction(direction):
    q = quat_z_to(direction)
    assert np.linalg.norm(q) == pytest.approx(1.0)
    R = quat_to_matrix(q)
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    d = np.asarray(direction, dtype=float)
    np.testing.assert_allclose(R @ [0.0, 0.0, 1.0], d / np.linalg.norm(d), atol=1e-12)


def test_unreachable_puck_raises():
    far = np.array([H["shoulder_m"][0] - 2.0, H["shoulder_m"][1], WS.table_top_z])
    with pytest.raises(ValueError, match="reach"):
        pose_for(far)


def test_puck_too_close_to_the_shoulder_raises():
    # The wrist would sit nearer the shoulder than |upper arm - forearm|: no elbow angle works.
    shoulder = np.array(H["shoulder_m"])
    puck = shoulder + [-(H["hand_m"] + 0.55 * PUCK_RADIUS), 0.0, -(WS.puck_height / 2 + 0.012 + 0.025)]
    with pytest.raises(ValueError, match="reach"):
        pose_for(puck)


def test_the_hands_pose_scales_with_the_table():
    """On a table of half the size (every length halved, ``scale`` 0.5) the pose is the reference
    pose halved about the origin: the camera sees the same hand over the same cells."""
    puck = WS.puck_rest_position(Cell(7, 4))
    full = pose_for(puck)
    half = human_arm_pose(np.asarray(H["shoulder_m"]) / 2, puck / 2, PUCK_RADIUS / 2, WS.puck_height / 2,
                          H["upper_arm_m"] / 2, H["forearm_m"] / 2, H["hand_m"] / 2, scale=0.5)
    for a, b in zip(full, half):
        np.testing.assert_allclose(b.start, a.start / 2, atol=1e-12)
        np.testing.assert_allclose(b.end, a.end / 2, atol=1e-12)
    unscaled = human_arm_pose(np.asarray(H["shoulder_m"]) / 2, puck / 2, PUCK_RADIUS / 2, WS.puck_height / 2,
                              H["upper_arm_m"] / 2, H["forearm_m"] / 2, H["hand_m"] / 2)
    assert abs(unscaled[2].end[2] - half[2].end[2]) > 0.005  # without it the fingertips float high
