"""Baxter's joint transforms from its URDF, for many samples at once (Rerun's per-joint helper
costs ~1 ms a call): the parent-from-child transform of every moving joint at given positions.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np


def _quaternion_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of xyzw quaternions, broadcasting."""
    ax, ay, az, aw = np.moveaxis(a, -1, 0)
    bx, by, bz, bw = np.moveaxis(b, -1, 0)
    return np.stack([aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw,
                     aw * bw - ax * bx - ay * by - az * bz], axis=-1)


def _rpy_quaternion(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """URDF's fixed-axis roll-pitch-yaw (R = Rz(yaw) Ry(pitch) Rx(roll)) as an xyzw quaternion."""
    qx = np.array([math.sin(roll / 2), 0.0, 0.0, math.cos(roll / 2)])
    qy = np.array([0.0, math.sin(pitch / 2), 0.0, math.cos(pitch / 2)])
    qz = np.array([0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)])
    return _quaternion_multiply(qz, _quaternion_multiply(qy, qx))


def _rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vectors ``v`` (..., 3) by the unit quaternion ``q`` (xyzw)."""
    u, w = q[:3], q[3]
    return v + 2.0 * np.cross(u, np.cross(u, v) + w * v)


@dataclass(frozen=True)
class UrdfJointModel:
    """A moving URDF joint: its frames, its fixed origin and its axis."""

    name: str
    parent: str
    child: str
    prismatic: bool
    origin_translation: np.ndarray  # (3,)
    origin_quaternion: np.ndarray  # (4,) xyzw
    axis: np.ndarray  # (3,) unit

    @classmethod
    def from_rerun(cls, joint) -> UrdfJointModel:
        axis = np.asarray(joint.axis, dtype=float)
        return cls(joint.name, joint.parent_link, joint.child_link, joint.joint_type == "prismatic",
                   np.asarray(joint.origin_xyz, dtype=float), _rpy_quaternion(*joint.origin_rpy),
                   axis / np.linalg.norm(axis))


def joint_transforms(joints: Sequence[UrdfJointModel], values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Parent-from-child transforms of ``joints`` at ``values`` (n, len(joints)): translations
    (n, j, 3) and xyzw quaternions (n, j, 4), all at once. Unclamped: a recording shows where a
    joint was, limits or not."""
    origin_t = np.array([j.origin_translation for j in joints]).reshape(-1, 3)
    origin_q = np.array([j.origin_quaternion for j in joints]).reshape(-1, 4)
    axes = np.array([j.axis for j in joints]).reshape(-1, 3)
    prismatic = np.array([j.prismatic for j in joints], dtype=bool)
    values = np.asarray(values, dtype=float)
    turn = np.where(prismatic, 0.0, values) / 2.0  # a prismatic joint turns nothing
    about_axis = np.concatenate([np.sin(turn)[..., None] * axes, np.cos(turn)[..., None]], axis=-1)
    slide = np.where(prismatic, values, 0.0)[..., None] * np.array([_rotate(q, a) for q, a in zip(origin_q, axes)]
                                                                   ).reshape(-1, 3)
    return origin_t + slide, _quaternion_multiply(origin_q, about_axis)
