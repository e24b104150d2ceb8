"""The simulated human demonstrator's arm: upper arm, forearm and hand, placed by two-link IK.

The human reaches in from the far side of the table and holds the puck with the hand resting on
its far rim, so the puck stays visible, as in the paper's demonstration images. Pure geometry:
the scene turns these poses into mocap bodies.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

SEGMENTS = ("upper_arm", "forearm", "hand")
# The hand's pose at the reference 4 cm cell (times ``scale``, the table's ``Workspace.scale``):
# the fingertips this far above the puck's top, the wrist this much higher than the fingertips.
FINGERTIPS_ABOVE_PUCK_M = 0.012
WRIST_RISE_M = 0.025


@dataclass(frozen=True)
class SegmentPose:
    name: str
    start: np.ndarray
    end: np.ndarray

    @property
    def centre(self) -> np.ndarray:
        return (self.start + self.end) / 2.0

    @property
    def length(self) -> float:
        return float(np.linalg.norm(self.end - self.start))

    @property
    def quat(self) -> np.ndarray:
        """Unit quaternion (w, x, y, z) turning +z onto the segment's direction."""
        return quat_z_to(self.end - self.start)


def quat_z_to(direction) -> np.ndarray:
    d = np.asarray(direction, dtype=float)
    d = d / np.linalg.norm(d)
    z = np.array([0.0, 0.0, 1.0])
    axis = np.cross(z, d)
    s = np.linalg.norm(axis)
    c = float(z @ d)
    if s < 1e-12:
        return np.array([1.0, 0.0, 0.0, 0.0]) if c > 0 else np.array([0.0, 1.0, 0.0, 0.0])
    angle = np.arctan2(s, c)
    axis = axis / s
    return np.concatenate([[np.cos(angle / 2.0)], np.sin(angle / 2.0) * axis])


def human_arm_pose(
    shoulder, puck_centre, puck_radius: float, puck_height: float,
    upper_arm: float, forearm: float, hand: float, scale: float = 1.0,
) -> tuple[SegmentPose, SegmentPose, SegmentPose]:
    """Segment poses for a hand holding the puck whose centre is ``puck_centre``; ``scale``: the
    table's against the reference table (``Workspace.scale``).

    Raises ValueError when the puck is out of the arm's reach.
    """
    shoulder = np.asarray(shoulder, dtype=float)
    puck = np.asarray(puck_centre, dtype=float)
    towards_human = shoulder[:2] - puck[:2]
    towards_human /= np.linalg.norm(towards_human)
    # Fingertips on the puck's rim nearest the human (the hand hides little of the puck), the
    # wrist further back and a little higher.
    tip = np.array([*(puck[:2] + 0.85 * puck_radius * towards_human),
                    puck[2] + puck_height / 2 + FINGERTIPS_ABOVE_PUCK_M * scale])
    # The hand segment is exactly ``hand`` long: it rises WRIST_RISE_M (at most the hand's length),
    # the rest of it horizontal.
    rise = min(WRIST_RISE_M * scale, hand)
    wrist = tip + np.array([*(np.sqrt(hand**2 - rise**2) * towards_human), rise])
    reach = wrist - shoulder
    distance = float(np.linalg.norm(reach))
    if distance >= upper_arm + forearm or distance <= abs(upper_arm - forearm):
        raise ValueError(
            f"the human arm cannot reach the puck at {puck.round(3).tolist()} "
            f"(needs {distance:.3f} m, arm spans {upper_arm + forearm:.3f} m)"
        )
    along = reach / distance
    # Elbow out to the human's right (+y: they face the robot, -x) and a little raised, as a
    # person leaning over a table holds it; straight up it would tower towards the camera.
    out = np.array([0.0, 1.0, 0.5])
    normal = out - (out @ along) * along
    normal /= np.linalg.norm(normal)
    cos_a = (upper_arm**2 + distance**2 - forearm**2) / (2 * upper_arm * distance)
    elbow = shoulder + upper_arm * (cos_a * along + np.sqrt(1 - cos_a**2) * normal)
    return (
        SegmentPose("upper_arm", shoulder, elbow),
        SegmentPose("forearm", elbow, wrist),
        SegmentPose("hand", wrist, tip),
    )
