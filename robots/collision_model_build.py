"""Generate a robot's ``collision_model.toml`` from its URDF (example-robot-data) and its build
file (``robots/<name>/collision_model_build.toml``: the robot's own choices): run once when either
changes, ``python -m lfp_baxter.robots.collision_model_build --robot NAME [--check]``.

What comes from where:

* each arm joint's origin and axis: the URDF's ``<joint>`` elements along the chain to the arm's
  tip, the fixed joints between two revolute ones folded into the next origin; the first arm's
  chain must be robot.toml's ``arm.joints``, another arm's joints robot.toml's ``[held]`` ones;
* each arm link's capsules (on the revolute joint the link is rigidly attached to): a collision
  cylinder as a capsule with its axis segment and radius; the rest of the link's geometry
  (meshes' vertices, boxes' and spheres' corners) enclosed by capsule_fit.enclose: the thinnest
  capsule around their convex hull, or two on the hull cut in two where that saves volume;
* the fingers: the collision geometry of the links the gripper's joints move (children of the
  build file's ``hand`` link), over their travel from the URDF's lower limit to the widest the
  robot opens them (robot.toml's ``gripper.open``, or the URDF's upper limit), enclosed by one
  capsule from ``start`` to the arm's tip (the point every grasp is planned for), ``table =
  false`` (they grasp on the table: the tip's own rule holds them); with ``hand_vertices``, the
  hand's own mesh vertices past ``start`` (a fixed jaw) go to the fingers too;
* the arm's tip: a link, or ``"ik"``: robot.toml's IK frame plus its TCP offset (``gripper``);
* the body: the build file's bands of a mesh (a capsule each, along a given axis or between
  given endpoints), its sphere groups (one capsule through the spheres' centres), its links
  (their collision geometry enclosed, in the root frame);
* ignored pairs: every pair of an arm's capsules, or of an arm's and the body's, in contact in at
  least ALWAYS of SAMPLES random configurations (neighbours along the arm); and the build
  file's ``mounted_joints``: capsules on the axis of one of the arm's first such joints (they
  only turn in place, in the body's housing) against the body's;
* ``not_over_table``: the build file's links whose capsules are not held to the table (a link that only turns
  about a vertical axis on the base keeps its height whatever the joints do).

Frames: the URDF's root frame (the envelope places it by ``[base]``). Needs the ``sim`` extra; the
bridge reads only the generated file (robots/collision_model.py). The fitting: robots/capsule_fit.py.
"""

from __future__ import annotations

import argparse
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from lfp_baxter.core.atomic_files import write_text_atomic
from lfp_baxter.robots import robot_model
from lfp_baxter.robots.capsule_fit import (MAX_PIECES, PIECE_GAIN, along_axis_capsule, convex_hull, enclose,
                                           hull_slab, segment_distance)
from lfp_baxter.robots.collision_model import (forward_kinematics, parse_collision_model, rotation_from_rpy,
                                               transform_from_xyz_rpy, transform_points)
from lfp_baxter.robots.description import RobotDescription, load_robot, robot_names
from lfp_baxter.robots.segment_distance import segment_distances
from lfp_baxter.robots.workspace import read_toml

__all__ = ["BUILD_FILE", "ALWAYS", "SAMPLES", "build_spec", "generate", "main", "robots_with_models"]

BUILD_FILE = "collision_model_build.toml"  # in the robot's folder
SAMPLES = 4000  # random configurations for the ignored pairs
ALWAYS = 0.99
SEED = 0
REVOLUTE_FINGER_STEPS = 9  # a turning finger's travel is sampled (a sliding one's two ends suffice)


def _numbers(element, key: str, default: str = "0 0 0") -> tuple[float, ...]:
    text = element.get(key, default) if element is not None else default
    return tuple(float(v) for v in text.split())


def _origin(joint: ET.Element) -> np.ndarray:
    origin = joint.find("origin")
    return transform_from_xyz_rpy(_numbers(origin, "xyz"), _numbers(origin, "rpy"))


def _corners(half: np.ndarray) -> np.ndarray:  # a box's 8 corners
    return np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).T.reshape(-1, 3) * half


class _Urdf:
    def __init__(self, robot: RobotDescription) -> None:
        self.robot, self.path = robot, robot_model.urdf_path(robot)
        root = ET.parse(self.path).getroot()
        self.joints = {j.get("name"): j for j in root.findall("joint")}
        self.links = {link.get("name"): link for link in root.findall("link")}
        self.child_joints: dict[str, list[ET.Element]] = {}
        self.parent_joint: dict[str, ET.Element] = {}
        for joint in root.findall("joint"):
            self.child_joints.setdefault(joint.find("parent").get("link"), []).append(joint)
            self.parent_joint[joint.find("child").get("link")] = joint
        self._meshes: dict[Path, np.ndarray] = {}

    def path_to(self, link: str) -> list[ET.Element]:
        """The joints from the root to ``link``, in order."""
        if link not in self.links:
            raise ValueError(f"{self.path} has no link {link!r}")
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

    def mesh_vertices(self, path: Path) -> np.ndarray:
        if path not in self._meshes:
            import trimesh  # the sim extra's

            self._meshes[path] = np.asarray(trimesh.load(str(path), force="mesh").vertices, dtype=float)
        return self._meshes[path]

    def collisions(self, link: str, pose: np.ndarray):
        """(shape element, its pose in the frame ``pose`` is given in) of each of ``link``'s
        collision elements."""
        for collision in self.links[link].findall("collision"):
            origin = collision.find("origin")
            yield collision.find("geometry")[0], pose @ transform_from_xyz_rpy(_numbers(origin, "xyz"), _numbers(origin, "rpy"))

    def cylinders(self, link: str, pose: np.ndarray):  # (a, b, radius) of each collision cylinder
        for shape, t in self.collisions(link, pose):
            if shape.tag == "cylinder":
                half = float(shape.get("length")) / 2
                yield t[:3, :3] @ [0, 0, -half] + t[:3, 3], t[:3, :3] @ [0, 0, half] + t[:3, 3], float(shape.get("radius"))

    def points(self, link: str, pose: np.ndarray, cylinders: bool = True) -> np.ndarray:
        """Points whose enclosure encloses ``link``'s collision geometry: the meshes' vertices,
        the corners of the boxes and of the cylinders' and spheres' bounding boxes (cylinders
        left out where they become capsules of their own)."""
        found = []
        for shape, t in self.collisions(link, pose):
            if shape.tag == "mesh":
                local = self.mesh_vertices(robot_model._mesh_path(self.robot, shape.get("filename")))
                local = local * np.array(_numbers(shape, "scale", "1 1 1"))
            elif shape.tag == "box":
                local = _corners(np.array(_numbers(shape, "size")) / 2)
            elif shape.tag == "cylinder" and cylinders:
                r, length = float(shape.get("radius")), float(shape.get("length"))
                local = _corners(np.array([r, r, length / 2]))
            elif shape.tag == "sphere":
                local = _corners(np.full(3, float(shape.get("radius"))))
            else:
                continue
            found.append(local @ t[:3, :3].T + t[:3, 3])
        return np.vstack(found) if found else np.zeros((0, 3))


def _rpy(rotation: np.ndarray) -> np.ndarray:
    """Roll, pitch, yaw of ``rotation`` (URDF's convention), exactly invertible by rotation_from_rpy."""
    pitch = np.arcsin(-np.clip(rotation[2, 0], -1.0, 1.0))
    if abs(np.cos(pitch)) > 1e-9:
        roll, yaw = np.arctan2(rotation[2, 1], rotation[2, 2]), np.arctan2(rotation[1, 0], rotation[0, 0])
    else:  # gimbal lock: roll folded into yaw
        roll, yaw = 0.0, np.arctan2(-rotation[0, 1], rotation[1, 1])
    rpy = np.array([roll, pitch, yaw])
    if np.abs(rotation_from_rpy(rpy) - rotation).max() > 1e-9:
        raise ValueError("cannot express a joint origin's rotation as roll-pitch-yaw")
    return rpy


def _named(name: str, pieces: list) -> list[tuple[str, tuple]]:
    if len(pieces) == 1:
        return [(name, pieces[0])]
    return [(f"{name}_{k + 1}", piece) for k, piece in enumerate(pieces)]


def _finger_points(urdf: _Urdf, hand: str) -> np.ndarray:
    """The geometry the gripper's joints move (children of ``hand``), in its frame, over their travel."""
    robot, points = urdf.robot, []
    for finger_joint in (j for j in urdf.child_joints.get(hand, []) if j.get("type") in ("prismatic", "revolute")):
        axis = np.array(_numbers(finger_joint.find("axis"), "xyz", "1 0 0"))
        limit = finger_joint.find("limit")
        lower, upper = float(limit.get("lower")), float(limit.get("upper"))
        if finger_joint.get("name") in robot.gripper_joints and robot.gripper_open > robot.gripper_closed:
            upper = min(upper, robot.gripper_open)  # the widest the robot opens it
        sliding = finger_joint.get("type") == "prismatic"
        for travel in (lower, upper) if sliding else np.linspace(lower, upper, REVOLUTE_FINGER_STEPS):
            motion = transform_from_xyz_rpy(axis * travel, (0, 0, 0)) if sliding else _turn(axis, travel)
            at = _origin(finger_joint) @ motion
            for link, pose in urdf.rigid_links(finger_joint.find("child").get("link")).items():
                points.append(urdf.points(link, at @ pose))
    if not points:
        raise ValueError(f"{urdf.path}: the hand {hand!r} has no finger joints (prismatic or revolute children)")
    return np.vstack(points)


def _turn(axis: np.ndarray, angle: float) -> np.ndarray:  # Rodrigues' formula
    k = axis / np.linalg.norm(axis)
    skew = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    t = np.eye(4)
    t[:3, :3] = np.eye(3) + np.sin(angle) * skew + (1 - np.cos(angle)) * skew @ skew
    return t


def _tip(robot: RobotDescription, arm: dict) -> tuple[str, np.ndarray, str]:
    """(the tip's link, its offset in that link, the point's name)."""
    if arm["tip"] == "ik":
        return robot.ik_frame, np.asarray(robot.tcp_offset_m, dtype=float), "gripper"
    return arm["tip"], np.zeros(3), arm["tip"]


def _arm(urdf: _Urdf, spec: dict, first: bool, not_over_table=(), fit=(MAX_PIECES, PIECE_GAIN)) -> dict:
    robot = urdf.robot
    tip_link, tip_offset, point_name = _tip(robot, spec)
    revolute = [j for j in urdf.path_to(tip_link) if j.get("type") == "revolute"]
    names = tuple(j.get("name") for j in revolute)
    if first and names != robot.arm_joints:
        raise ValueError(f"the URDF's {spec['side']} arm chain is {list(names)}, not {list(robot.arm_joints)}")
    if not first and not set(names) <= set(robot.held_joints):
        raise ValueError(f"the URDF's {spec['side']} arm chain {list(names)} is not among {robot.robot_file}'s [held] joints")
    fingers = spec.get("fingers", {})
    hand = fingers.get("hand")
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
            rest = urdf.points(link, pose, cylinders=False)
            if link == hand:
                a = pose[:3, :3] @ np.asarray(fingers["start"], dtype=float) + pose[:3, 3]
                tip = urdf.rigid_links(link)[tip_link]
                b = pose[:3, :3] @ (tip[:3, :3] @ tip_offset + tip[:3, 3]) + pose[:3, 3]
                corners = pose[:3, :3] @ _finger_points(urdf, link).T + pose[:3, 3:4]
                if fingers.get("hand_vertices", False) and len(rest):  # the hand's part past start: a fixed jaw
                    hull, axis = convex_hull(rest), (b - a) / np.linalg.norm(b - a)
                    cut, far = float(a @ axis), float(np.abs(rest).max() * 4 + np.abs(a).max())
                    corners = np.hstack([corners, hull_slab(hull, axis, cut, cut + far).T])
                    rest = hull_slab(hull, axis, cut - far, cut)
                name = fingers.get("name", f"{spec['side']}_fingers")
                if fingers.get("fit", "segment") == "segment":
                    pieces = [(name, (a, b, float(segment_distance(corners.T, a, b).max())))]
                else:  # enclosed as a link is
                    pieces = _named(name, enclose(corners.T, *fit))
                for name, (pa, pb, radius) in pieces:
                    capsules.append({"name": name, "frame": frame, "a": pa, "b": pb, "radius": radius, "table": False})
            if len(rest):
                for name, (a, b, r) in _named(link, enclose(rest, *fit)):
                    capsules.append({"name": name, "frame": frame, "a": a, "b": b, "radius": r,
                                     "table": link not in not_over_table})
            if link == tip_link:
                points.append({"name": point_name, "frame": frame, "xyz": pose[:3, :3] @ tip_offset + pose[:3, 3]})
    if not points:
        raise ValueError(f"the {spec['side']} arm's tip {tip_link!r} rides on no arm joint")
    return {"side": spec["side"], "joint": joints, "capsule": capsules, "point": points}


def _body(urdf: _Urdf, spec: dict, fit=(MAX_PIECES, PIECE_GAIN)) -> list[dict]:
    capsules = []
    meshes = robot_model.urdf_path(urdf.robot).parent.parent / "meshes"
    for band in spec.get("band", []):
        vertices = urdf.mesh_vertices(meshes / band["mesh"])
        z0, z1 = band["z"]
        a, b, radius = along_axis_capsule(vertices[(vertices[:, 2] >= z0) & (vertices[:, 2] <= z1)], band["axis"])
        capsules.append({"name": band["name"], "a": a, "b": b, "radius": radius})
    for group in spec.get("spheres", []):  # spheres fixed to the root: one capsule through the centres
        centres, radii = [], []
        for joint in urdf.joints.values():
            child = joint.find("child").get("link")
            if child.startswith(group["links_prefix"]):
                for collision in urdf.links[child].findall("collision"):
                    centres.append((_origin(joint) @ np.append(_numbers(collision.find("origin"), "xyz"), 1))[:3])
                    radii.append(float(collision.find("geometry")[0].get("radius")))
        capsules.append({"name": group["name"], "a": centres[0], "b": centres[-1], "radius": max(radii)})
    root = next(link for link in urdf.links if link not in urdf.parent_joint)
    poses = urdf.rigid_links(root)
    for link in spec.get("links", []):
        if link not in poses:
            raise ValueError(f"{urdf.path}: body link {link!r} is not fixed to the root {root!r}")
        for name, (a, b, r) in _named(link, enclose(urdf.points(link, poses[link]), *fit)):
            capsules.append({"name": name, "a": a, "b": b, "radius": r})
    return capsules


def _ignored_pairs(robot: RobotDescription, text: str, mounted_joints: int) -> list[list[str]]:
    """Pairs that touch by construction: in contact in most random configurations of the arm."""
    model = parse_collision_model(text)
    rng = np.random.default_rng(SEED)
    pairs = []
    for arm in model.arms.values():
        limits = robot.shipped_limits(arm.joints)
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
                mounted = second in body and capsule.joint < mounted_joints and on_own_axis
                if touching.mean() >= ALWAYS or mounted:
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


def build_spec(robot: RobotDescription) -> dict:
    """The robot's build file (its folder's BUILD_FILE); ValueError naming what is missing."""
    path = robot.folder / BUILD_FILE
    if not path.is_file():
        raise ValueError(f"robot {robot.name!r} has no {BUILD_FILE} in {robot.folder}: nothing to build its collision "
                         "model from (docs/architecture.md \"Adding a robot\")")
    spec = read_toml(path, "collision model build file")
    for key in ("header", "arm", "body"):
        if key not in spec:
            raise ValueError(f"collision model build file {path} lacks the entry {key!r}")
    return spec


def generate(robot: RobotDescription) -> str:
    """The text of ``robot``'s ``collision_model.toml`` as its URDF and build file give it now."""
    spec = build_spec(robot)
    urdf = _Urdf(robot)
    fit = (int(spec.get("max_pieces", MAX_PIECES)), float(spec.get("piece_gain", PIECE_GAIN)))
    lines = [f"# {line}" if line else "#" for line in spec["header"]]
    lines += [f'source = "{robot.urdf} sha256:{robot_model.mesh_fingerprint(robot)}"', ""]
    for k, arm_spec in enumerate(spec["arm"]):
        arm = _arm(urdf, arm_spec, first=k == 0, not_over_table=spec.get("not_over_table", ()), fit=fit)
        lines.append(f"[[arm]]\nside = \"{arm['side']}\"\n")
        lines += [_table("arm.joint", j) for j in arm["joint"]]
        lines += [_table("arm.capsule", c) for c in arm["capsule"]]
        lines += [_table("arm.point", p) for p in arm["point"]]
    lines.append("[body]")
    lines += [_table("body.capsule", c) for c in _body(urdf, spec["body"], fit)]
    text = "\n".join(lines) + "\n[ignored_pairs]\npairs = []\n"
    pairs = _ignored_pairs(robot, text, int(spec.get("mounted_joints", 0)))
    return text.replace("pairs = []\n", "pairs = [\n" + "".join(f'    ["{a}", "{b}"],\n' for a, b in pairs) + "]\n")


def robots_with_models() -> tuple[str, ...]:  # the catalogue's robots that name a collision model
    return tuple(n for n in robot_names() if load_robot(n).collision_model_file is not None)


def main(argv: list[str] | None = None, robot: str | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    if robot is None:
        parser.add_argument("--robot", action="append", choices=robot_names(),
                            help="the robot (repeat for several; default: every robot that names a collision model)")
    parser.add_argument("--check", action="store_true", help="exit 1 if a shipped file differs from what the URDF gives")
    args = parser.parse_args(argv)
    names = [robot] if robot is not None else (args.robot or list(robots_with_models()))
    stale = 0
    for name in names:
        description = load_robot(name)
        out = description.collision_model_file
        if out is None:
            raise SystemExit(f"{description.robot_file} names no collision_model: add collision_model = "
                             f"\"collision_model.toml\" there first")
        print(f"{name}: building from {robot_model.urdf_path(description).name} ...", file=sys.stderr, flush=True)
        text = generate(description)
        if args.check:
            same = out.exists() and out.read_text() == text
            print(f"{out}: {'up to date' if same else 'DIFFERS from what the URDF gives: regenerate it'}")
            stale += not same
            continue
        write_text_atomic(out, text)
        print(f"wrote {out}", file=sys.stderr)
    return int(stale > 0)


if __name__ == "__main__":
    sys.exit(main())
