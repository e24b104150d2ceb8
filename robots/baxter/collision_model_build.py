"""Generate ``collision_model.toml`` from Baxter's URDF (example-robot-data): run once when the
URDF changes, ``python -m lfp_baxter.robots.baxter.collision_model_build [--check]``.

What comes from where:

* each arm joint's origin and axis: the URDF's ``<joint>`` elements, the fixed joints between
  two revolute ones folded into the next origin;
* each arm link's capsules: its URDF collision cylinders (radius r, length L along z) as
  capsules with the same axis segment and radius, folded into the frame of the revolute joint
  the link rides on. The cylinders' end caps make neighbouring links overlap; those pairs are
  ignored (below);
* the gripper: the URDF's collision boxes of the fingers, wide open, enclosed by one capsule
  from the gripper's base to the ``<side>_gripper`` frame (between the finger tips, the point
  every grasp is planned for); the gripper's base cylinder (across the fingers) as a capsule;
* the body: the torso's and the pedestal's collision meshes cut in bands of height, each band
  enclosed by a capsule (BODY_BANDS), its radius the farthest vertex in the band; the
  head's two collision spheres as one capsule;
* ignored pairs: every pair of an arm's capsules, or of an arm's and the body's, that the
  random configurations of SAMPLES find in contact in at least ALWAYS of them (neighbours
  along the arm, whose capsules overlap at the joint between them); and the shoulder's
  capsules that lie on the axis of s0 or s1 (they move only as s0 turns the shoulder about
  the mount) against the body's, in which the arm is mounted: the URDF's limits of s0 keep
  the real links apart.

Needs the ``sim`` extra (example-robot-data, trimesh + pycollada for the meshes); the bridge
reads only the generated file.
"""

from __future__ import annotations

import argparse
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from lfp_baxter.core.atomic_files import write_text_atomic
from lfp_baxter.robots import robot_model
from lfp_baxter.robots.baxter import model as baxter
from lfp_baxter.robots.baxter.collision_model import (COLLISION_MODEL_FILE, forward_kinematics, parse_collision_model,
                                                      rotation_from_rpy, transform_from_xyz_rpy, transform_points)
from lfp_baxter.robots.segment_distance import segment_distances

SIDES = ("right", "left")
GRIPPER_SEGMENT_START_M = 0.02  # along the gripper base's z: where the fingers start
# (name, mesh, z-range of the mesh's vertices it encloses, axis): the torso's lower part, its
# shoulder housings (the arms' mounts), its back, its top, its neck; the pedestal's column and
# its foot. An axis "x", "y" or "z": the capsule's segment runs that way through the band's
# middle, its length chosen for the smallest radius (the torso is box-like: it lies along the
# band's widest side); given endpoints: the pedestal's mesh has vertices only at its top ring
# and its legs, the column between them is drawn from the top ring down.
BODY_BANDS = (
    ("torso_lower", "torso/base_link_collision.DAE", (-0.07, 0.05), "y"),
    ("torso_shoulders", "torso/base_link_collision.DAE", (0.05, 0.25), "y"),
    ("torso_back", "torso/base_link_collision.DAE", (0.25, 0.45), "y"),
    ("torso_top", "torso/base_link_collision.DAE", (0.45, 0.62), "y"),
    ("torso_neck", "torso/base_link_collision.DAE", (0.62, 0.90), "z"),
    ("pedestal_column", "base/pedestal_link_collision.DAE", (-0.10, 0.0), ((0.0, 0.0, -0.60), (0.0, 0.0, -0.15))),
    ("pedestal_foot", "base/pedestal_link_collision.DAE", (-0.95, -0.60), "x"),
)
SAMPLES = 4000  # random configurations for the ignored pairs
ALWAYS = 0.99
SHOULDER_JOINTS = 2
SEED = 0


def _numbers(element, key: str, default: str = "0 0 0") -> tuple[float, ...]:
    text = element.get(key, default) if element is not None else default
    return tuple(float(v) for v in text.split())


def _origin(joint: ET.Element) -> np.ndarray:
    origin = joint.find("origin")
    return transform_from_xyz_rpy(_numbers(origin, "xyz"), _numbers(origin, "rpy"))


class _Urdf:
    def __init__(self, path: Path) -> None:
        root = ET.parse(path).getroot()
        self.joints = {j.get("name"): j for j in root.findall("joint")}
        self.links = {link.get("name"): link for link in root.findall("link")}
        self.child_joints: dict[str, list[ET.Element]] = {}
        self.parent_joint: dict[str, ET.Element] = {}
        for joint in root.findall("joint"):
            self.child_joints.setdefault(joint.find("parent").get("link"), []).append(joint)
            self.parent_joint[joint.find("child").get("link")] = joint

    def path_to(self, link: str) -> list[ET.Element]:
        """The joints from the base to ``link``, in order."""
        joints = []
        while link in self.parent_joint:
            joint = self.parent_joint[link]
            joints.append(joint)
            link = joint.find("parent").get("link")
        return joints[::-1]

    def rigid_links(self, link: str) -> dict[str, np.ndarray]:
        """Every link rigidly attached to ``link`` (through fixed joints only), with its pose in
        ``link``'s frame."""
        found, todo = {link: np.eye(4)}, [link]
        while todo:
            parent = todo.pop()
            for joint in self.child_joints.get(parent, []):
                if joint.get("type") == "fixed":
                    child = joint.find("child").get("link")
                    found[child] = found[parent] @ _origin(joint)
                    todo.append(child)
        return found

    def cylinders(self, link: str, pose: np.ndarray):
        for collision in self.links[link].findall("collision"):
            shape = collision.find("geometry")[0]
            if shape.tag != "cylinder":
                continue
            origin = collision.find("origin")
            t = pose @ transform_from_xyz_rpy(_numbers(origin, "xyz"), _numbers(origin, "rpy"))
            half = float(shape.get("length")) / 2
            yield t[:3, :3] @ [0, 0, -half] + t[:3, 3], t[:3, :3] @ [0, 0, half] + t[:3, 3], float(shape.get("radius"))


def _segment_distance(points: np.ndarray, a, b) -> np.ndarray:
    a, b = np.asarray(a, float), np.asarray(b, float)
    s = np.clip((points - a) @ (b - a) / max(float((b - a) @ (b - a)), 1e-12), 0.0, 1.0)
    return np.linalg.norm(points - (a + s[:, None] * (b - a)), axis=1)


def _finger_corners(urdf: _Urdf, side: str) -> np.ndarray:
    """The corners of the fingers' collision boxes, in the gripper base's frame, wide open and closed."""
    base = f"{side}_gripper_base_link"
    corners = []
    for finger_joint in (j for j in urdf.child_joints[base] if j.get("type") == "prismatic"):
        axis = np.array(_numbers(finger_joint.find("axis"), "xyz"))
        limit = finger_joint.find("limit")
        for travel in (float(limit.get("lower")), float(limit.get("upper"))):
            at = _origin(finger_joint) @ transform_from_xyz_rpy(axis * travel, (0, 0, 0))
            for link, pose in urdf.rigid_links(finger_joint.find("child").get("link")).items():
                for collision in urdf.links[link].findall("collision"):
                    shape = collision.find("geometry")[0]
                    origin = collision.find("origin")
                    t = at @ pose @ transform_from_xyz_rpy(_numbers(origin, "xyz"), _numbers(origin, "rpy"))
                    if shape.tag == "box":
                        half = np.array(_numbers(shape, "size")) / 2
                    else:  # a cylinder tip: its bounding box
                        r, length = float(shape.get("radius")), float(shape.get("length"))
                        half = np.array([r, r, length / 2])
                    for signs in np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).T.reshape(-1, 3):
                        corners.append(t[:3, :3] @ (signs * half) + t[:3, 3])
    return np.array(corners)


def _arm(urdf: _Urdf, side: str) -> dict:
    revolute = [j for j in urdf.path_to(f"{side}_gripper") if j.get("type") == "revolute"]
    names = [j.get("name") for j in revolute]
    expected = list(baxter.RIGHT_ARM_JOINTS if side == "right" else baxter.LEFT_ARM_JOINTS)
    if names != expected:
        raise ValueError(f"the URDF's {side} arm chain is {names}, not {expected}")
    joints, capsules, points = [], [], []
    for k, joint in enumerate(revolute):
        # origin of this joint in the previous revolute joint's child frame: the fixed joints folded in
        path = urdf.path_to(joint.find("child").get("link"))
        start = path.index(revolute[k - 1]) + 1 if k else 0
        origin = np.eye(4)
        for step in path[start:]:
            origin = origin @ _origin(step)
        joints.append({"name": joint.get("name"), "xyz": origin[:3, 3], "rpy": _rpy(origin[:3, :3]),
                       "axis": np.array(_numbers(joint.find("axis"), "xyz", "1 0 0"))})
        frame = joint.get("name")
        for link, pose in urdf.rigid_links(joint.find("child").get("link")).items():
            for a, b, r in urdf.cylinders(link, pose):
                capsules.append({"name": link, "frame": frame, "a": a, "b": b, "radius": r, "table": True})
            if link == f"{side}_gripper_base_link":
                corners = pose[:3, :3] @ _finger_corners(urdf, side).T + pose[:3, 3:4]
                a = pose[:3, :3] @ [0, 0, GRIPPER_SEGMENT_START_M] + pose[:3, 3]
                tip = urdf.rigid_links(link)[f"{side}_gripper"]
                b = pose[:3, :3] @ tip[:3, 3] + pose[:3, 3]
                radius = float(_segment_distance(corners.T, a, b).max())
                capsules.append({"name": f"{side}_fingers", "frame": frame, "a": a, "b": b, "radius": radius,
                                 "table": False})
            if link == f"{side}_gripper":
                points.append({"name": link, "frame": frame, "xyz": pose[:3, 3]})
    return {"side": side, "joint": joints, "capsule": capsules, "point": points}


def _rpy(rotation: np.ndarray) -> np.ndarray:
    """Roll, pitch, yaw of ``rotation`` (URDF's convention), exactly invertible by _rotation_rpy."""
    pitch = np.arcsin(-np.clip(rotation[2, 0], -1.0, 1.0))
    if abs(np.cos(pitch)) > 1e-9:
        roll, yaw = np.arctan2(rotation[2, 1], rotation[2, 2]), np.arctan2(rotation[1, 0], rotation[0, 0])
    else:  # gimbal lock: roll folded into yaw
        roll, yaw = 0.0, np.arctan2(-rotation[0, 1], rotation[1, 1])
    rpy = np.array([roll, pitch, yaw])
    if np.abs(rotation_from_rpy(rpy) - rotation).max() > 1e-9:
        raise ValueError("cannot express a joint origin's rotation as roll-pitch-yaw")
    return rpy


def _enclosing_capsule(vertices: np.ndarray, axis) -> tuple[np.ndarray, np.ndarray, float]:
    """A capsule enclosing ``vertices``: on the given endpoints, or along ``axis`` ("x", "y",
    "z") through the middle of their bounding box, the length giving the smallest radius."""
    if not isinstance(axis, str):
        a, b = (np.array(v, dtype=float) for v in axis)
        return a, b, float(_segment_distance(vertices, a, b).max())
    k = "xyz".index(axis)
    middle = (vertices.min(axis=0) + vertices.max(axis=0)) / 2
    half_extent = (vertices[:, k].max() - vertices[:, k].min()) / 2
    best = None
    for half in np.linspace(0.0, half_extent, 41):
        a, b = middle.copy(), middle.copy()
        a[k] -= half
        b[k] += half
        radius = float(_segment_distance(vertices, a, b).max())
        if best is None or radius < best[2] - 1e-12:
            best = (a, b, radius)
    return best


def _body(urdf: _Urdf) -> list[dict]:
    import trimesh  # the sim extra's

    meshes, capsules = {}, []
    for name, mesh, (z0, z1), axis in BODY_BANDS:
        if mesh not in meshes:
            meshes[mesh] = trimesh.load(str(robot_model.urdf_path(baxter.baxter()).parent.parent / "meshes" / mesh), force="mesh").vertices
        vertices = meshes[mesh]
        a, b, radius = _enclosing_capsule(vertices[(vertices[:, 2] >= z0) & (vertices[:, 2] <= z1)], axis)
        capsules.append({"name": name, "a": a, "b": b, "radius": radius})
    # the head's collision spheres (fixed to the base): one capsule through both centres
    centres, radii = [], []
    for joint in urdf.joints.values():
        child = joint.find("child").get("link")
        if child.startswith("collision_head_link"):
            for collision in urdf.links[child].findall("collision"):
                centres.append((_origin(joint) @ np.append(_numbers(collision.find("origin"), "xyz"), 1))[:3])
                radii.append(float(collision.find("geometry")[0].get("radius")))
    capsules.append({"name": "head", "a": centres[0], "b": centres[-1], "radius": max(radii)})
    return capsules


def _ignored_pairs(text: str) -> list[list[str]]:
    """Pairs that touch by construction: in contact in most random configurations of the arm."""
    model = parse_collision_model(text)
    rng = np.random.default_rng(SEED)
    pairs = []
    for arm in model.arms.values():
        limits = baxter.baxter().shipped_limits(arm.joints)
        lower, upper = (np.array([limits[j][i] for j in arm.joints]) for i in (0, 1))
        frames = forward_kinematics(arm, rng.uniform(lower, upper, (SAMPLES, len(arm.joints))))
        ends = {}
        for c in arm.capsules:
            ends[c.name] = (transform_points(frames[:, [c.joint]], c.a[None])[:, 0],
                            transform_points(frames[:, [c.joint]], c.b[None])[:, 0], c.radius)
        for c in model.body:
            ends[c.name] = (np.broadcast_to(c.a, (SAMPLES, 3)), np.broadcast_to(c.b, (SAMPLES, 3)), c.radius)
        names = [c.name for c in arm.capsules]
        body = {c.name for c in model.body}
        others = names + sorted(body, key=[c.name for c in model.body].index)
        for i, first in enumerate(names):
            for second in others[i + 1:]:
                (a1, b1, r1), (a2, b2, r2) = ends[first], ends[second]
                touching = segment_distances(a1, b1, a2, b2) < r1 + r2
                capsule = arm.capsules[i]
                on_own_axis = not (np.any(capsule.a[:2]) or np.any(capsule.b[:2]))  # turning its joint turns it in place
                shoulder_in_body = second in body and capsule.joint < SHOULDER_JOINTS and on_own_axis
                if touching.mean() >= ALWAYS or shoulder_in_body:
                    pairs.append(sorted((first, second)))
    return sorted(pairs)


def _format(value) -> str:
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (float, np.floating)):
        return repr(round(float(value), 9) + 0.0)
    return "[" + ", ".join(_format(float(v)) for v in value) + "]"


def _table(header: str, entry: dict) -> str:
    return f"[[{header}]]\n" + "".join(f"{key} = {_format(value)}\n" for key, value in entry.items())


def generate() -> str:
    """The text of ``collision_model.toml`` as the URDF gives it now."""
    urdf = _Urdf(robot_model.urdf_path(baxter.baxter()))
    lines = ["# Baxter's arms and body for the bridge's safety envelope: GENERATED from the URDF of",
             "# example-robot-data by robots/baxter/collision_model_build.py (see there for what comes",
             "# from where); do not edit. Frames: Baxter's base frame; metres, radians.",
             f'source = "baxter_description/urdf/baxter.urdf sha256:{robot_model.mesh_fingerprint(baxter.baxter())}"', ""]
    for side in SIDES:
        arm = _arm(urdf, side)
        lines.append(f"[[arm]]\nside = \"{side}\"\n")
        lines += [_table("arm.joint", j) for j in arm["joint"]]
        lines += [_table("arm.capsule", c) for c in arm["capsule"]]
        lines += [_table("arm.point", p) for p in arm["point"]]
    lines.append("[body]")
    lines += [_table("body.capsule", c) for c in _body(urdf)]
    text = "\n".join(lines) + "\n[ignored_pairs]\npairs = []\n"
    pairs = _ignored_pairs(text)
    return text.replace("pairs = []\n", "pairs = [\n" + "".join(f'    ["{a}", "{b}"],\n' for a, b in pairs) + "]\n")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--check", action="store_true", help="exit 1 if the shipped file differs from what the URDF gives")
    parser.add_argument("--out", type=Path, default=COLLISION_MODEL_FILE)
    args = parser.parse_args(argv)
    text = generate()
    if args.check:
        same = args.out.exists() and args.out.read_text() == text
        print(f"{args.out}: {'up to date' if same else 'DIFFERS from what the URDF gives: regenerate it'}")
        return 0 if same else 1
    write_text_atomic(args.out, text)
    print(f"wrote {args.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
