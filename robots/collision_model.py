"""A robot's kinematics and collision capsules as shipped data (``robots/<name>/collision_model.toml``,
named by its robot.toml's ``collision_model``), and numpy forward kinematics over them: what the
bridge's safety envelope needs, without the URDF's package, pinocchio or MuJoCo.

Each file is generated from the robot's URDF by ``robots/collision_model_build.py`` (``python -m
lfp_baxter.robots.collision_model_build --robot NAME``); tests/robots/test_collision_model.py
checks that it equals what the generator makes now and that the forward kinematics here match
pinocchio's. Frames: the URDF's root frame (Baxter's ``base``, the Panda's ``panda_link0``, the
SO-101's ``base_link``); ``CollisionModel.placed(base)`` puts it where robot.toml's ``[base]``
stands the robot in the workspace frame, the frame the envelope's table and box are in.

An arm is a serial chain of revolute joints; every capsule and point of the arm rides on the
child link of one joint (``joint`` its index in the chain), in that link's frame. The body's
capsules (Baxter's torso, head, pedestal; a single arm's fixed base) are fixed in the base frame.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, replace
from functools import lru_cache
from pathlib import Path

import numpy as np

__all__ = ["ArmChain", "Capsule", "CollisionModel", "forward_kinematics",
           "load_collision_model", "parse_collision_model",
           "rotation_from_rpy", "transform_from_xyz_rpy", "transform_points"]

@dataclass(frozen=True)
class Capsule:
    """A segment ``a``-``b`` swept by a sphere of ``radius`` (m); ``joint``: the index of the
    chain joint whose child frame it is given in (-1: the base frame)."""

    name: str
    joint: int
    a: np.ndarray
    b: np.ndarray
    radius: float
    table: bool = True  # checked against the table (the fingers are not: they grasp on it)


@dataclass(frozen=True)
class ArmChain:
    """One arm: its revolute joints in order, each with its origin in the previous joint's
    child frame (the first: in the base frame) as a 4x4 transform and its unit axis; its
    capsules; and named points (the gripper's)."""

    side: str
    joints: tuple[str, ...]
    origins: np.ndarray  # (J, 4, 4)
    axes: np.ndarray  # (J, 3)
    capsules: tuple[Capsule, ...]
    points: dict[str, tuple[int, np.ndarray]]  # name -> (joint index, xyz in its child frame)

    def reach(self) -> np.ndarray:
        """For each joint j, a bound on the distance from joint j's axis of any point of any
        capsule (radius included) or named point the joint moves: a turn of dq at joint j moves
        none of them more than reach[j] * |dq|."""
        n = len(self.joints)
        # the farthest any capsule or point on link k lies from link k's origin
        local = np.zeros(n)
        for capsule in self.capsules:
            extent = max(np.linalg.norm(capsule.a), np.linalg.norm(capsule.b)) + capsule.radius
            local[capsule.joint] = max(local[capsule.joint], extent)
        for joint, xyz in self.points.values():
            local[joint] = max(local[joint], float(np.linalg.norm(xyz)))
        offsets = np.linalg.norm(self.origins[:, :3, 3], axis=1)  # origin k in frame k-1
        reach = np.zeros(n)
        for j in range(n):
            # from joint j's origin: along the chain to link k's origin, then out to its farthest point
            reach[j] = max(offsets[j + 1:k + 1].sum() + local[k] for k in range(j, n))
        return reach


@dataclass(frozen=True)
class CollisionModel:
    """The arms (Baxter's two, or one), the body's capsules, and the pairs never checked (they
    touch by construction: neighbours along an arm, Baxter's shoulders in their housings)."""

    arms: dict[str, ArmChain]
    body: tuple[Capsule, ...]
    ignored_pairs: frozenset[frozenset[str]]
    source: str

    def placed(self, rotation: np.ndarray, position) -> CollisionModel:
        """The model with its root frame at ``position`` turned by ``rotation`` (3 x 3) in the
        frame it is wanted in (the workspace's: robot.toml's ``[base]``); itself where that is
        the identity."""
        rotation, position = np.asarray(rotation, dtype=float), np.asarray(position, dtype=float)
        if np.array_equal(rotation, np.eye(3)) and not position.any():
            return self
        root = np.eye(4)
        root[:3, :3], root[:3, 3] = rotation, position
        arms = {side: replace(arm, origins=np.concatenate([(root @ arm.origins[0])[None], arm.origins[1:]]))
                for side, arm in self.arms.items()}
        body = tuple(replace(c, a=rotation @ c.a + position, b=rotation @ c.b + position) for c in self.body)
        return replace(self, arms=arms, body=body)

    def arm_of(self, joints) -> ArmChain:
        """The arm whose joints are ``joints`` (same names, same order); ValueError otherwise."""
        joints = tuple(joints)
        for arm in self.arms.values():
            if arm.joints == joints:
                return arm
        raise ValueError(f"the collision model has no arm with joints {list(joints)} (it has "
                         + "; ".join(f"{side}: {list(arm.joints)}" for side, arm in self.arms.items()) + ")")


def rotation_from_rpy(rpy) -> np.ndarray:
    """URDF's fixed-axis roll-pitch-yaw: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def transform_from_xyz_rpy(xyz, rpy) -> np.ndarray:
    t = np.eye(4)
    t[:3, :3] = rotation_from_rpy(rpy)
    t[:3, 3] = xyz
    return t


def _vector(entry: dict, key: str, where: str) -> np.ndarray:
    value = np.asarray(entry.get(key), dtype=float)
    if value.shape != (3,) or not np.all(np.isfinite(value)):
        raise ValueError(f"{where}: {key} must be 3 finite numbers, got {entry.get(key)!r}")
    return value


def _capsule(entry: dict, joints: tuple[str, ...], where: str) -> Capsule:
    frame = entry.get("frame", "base")
    if frame != "base" and frame not in joints:
        raise ValueError(f"{where}: capsule {entry.get('name')!r} rides on {frame!r}, not a joint of {list(joints)}")
    radius = float(entry.get("radius", -1.0))
    if not radius >= 0:
        raise ValueError(f"{where}: capsule {entry.get('name')!r} needs a radius >= 0")
    return Capsule(str(entry["name"]), joints.index(frame) if frame != "base" else -1,
                   _vector(entry, "a", where), _vector(entry, "b", where), radius, bool(entry.get("table", True)))


def parse_collision_model(text: str, where: str = "collision model") -> CollisionModel:
    """The model from the TOML text of ``collision_model.toml``; ValueError naming what is wrong."""
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise ValueError(f"{where} is not valid TOML: {error}") from None
    try:
        arms = {}
        for arm in raw["arm"]:
            joints = tuple(j["name"] for j in arm["joint"])
            origins = np.stack([transform_from_xyz_rpy(_vector(j, "xyz", where), _vector(j, "rpy", where)) for j in arm["joint"]])
            axes = np.stack([_vector(j, "axis", where) for j in arm["joint"]])
            axes = axes / np.linalg.norm(axes, axis=1, keepdims=True)
            capsules = tuple(_capsule(c, joints, where) for c in arm["capsule"])
            if any(c.joint < 0 for c in capsules):
                raise ValueError(f"{where}: every capsule of arm {arm['side']} rides on one of its joints")
            points = {p["name"]: (joints.index(p["frame"]), _vector(p, "xyz", where)) for p in arm["point"]}
            arms[arm["side"]] = ArmChain(arm["side"], joints, origins, axes, capsules, points)
        body = tuple(_capsule(c, (), where) for c in raw["body"]["capsule"])
        names = {c.name for c in body} | {c.name for a in arms.values() for c in a.capsules}
        ignored = frozenset(frozenset(pair) for pair in raw["ignored_pairs"]["pairs"])
        unknown = sorted(n for pair in ignored for n in pair if n not in names)
        if unknown:
            raise ValueError(f"{where}: ignored_pairs names capsules that do not exist: {unknown}")
        return CollisionModel(arms, body, ignored, str(raw.get("source", "")))
    except (KeyError, TypeError) as error:
        raise ValueError(f"{where} lacks or misstates the entry {error}") from None


@lru_cache(maxsize=4)
def load_collision_model(path: str | Path) -> CollisionModel:
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise FileNotFoundError(f"collision model file not found: {path}") from None
    return parse_collision_model(text, str(path))


def forward_kinematics(arm: ArmChain, q) -> np.ndarray:
    """The child frame of every joint at each of the configurations ``q`` (N x J): N x J x 4 x 4,
    in the base frame. Vectorised over N (Rodrigues' formula per joint)."""
    q = np.atleast_2d(np.asarray(q, dtype=float))
    n, count = q.shape[0], len(arm.joints)
    if q.shape[1] != count:
        raise ValueError(f"forward_kinematics: {count} joint values per configuration expected, got {q.shape[1]}")
    frames = np.empty((n, count, 4, 4))
    current = np.broadcast_to(np.eye(4), (n, 4, 4))
    for j in range(count):
        k = arm.axes[j]
        skew = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
        s, c = np.sin(q[:, j])[:, None, None], np.cos(q[:, j])[:, None, None]
        rotation = np.eye(3) + s * skew + (1.0 - c) * (skew @ skew)  # N x 3 x 3
        joint = np.zeros((n, 4, 4))
        joint[:, :3, :3] = arm.origins[j, :3, :3] @ rotation
        joint[:, :3, 3] = arm.origins[j, :3, 3]
        joint[:, 3, 3] = 1.0
        current = current @ joint
        frames[:, j] = current
    return frames


def transform_points(frames: np.ndarray, points: np.ndarray) -> np.ndarray:
    """``points`` (P x 3, each in one frame) through ``frames`` (N x P x 4 x 4): N x P x 3."""
    return (frames[..., :3, :3] @ points[..., None])[..., 0] + frames[..., :3, 3]
