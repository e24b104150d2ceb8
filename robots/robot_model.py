"""A robot of the catalogue as example-robot-data ships it, made loadable by MuJoCo and posed by
pinocchio: every function takes the robot's ``RobotDescription`` (``lfp_baxter.robots.description``).

MuJoCo reads neither COLLADA (.DAE) meshes nor ``package://`` paths, so the visual meshes are
converted once to STL (trimesh + pycollada; an STL is copied as it is) into the cache folder
(``lfp_baxter.robots.cache``, ``<name>_meshes``) and the URDF is rewritten to point at them. The
cache is regenerated whenever it is missing or was written by an older converter; it is never
committed. Mesh paths may be ``package://example-robot-data/robots/...``, ``package://<package>/...``
(a folder of example-robot-data's robots/), relative to the URDF, or absolute.

Collision elements are dropped for MuJoCo: the arm does not collide with anything in this scene
(the puck is carried by a weld, see drivers/mujoco_sim), so they would only cost physics time.
Inertials come from the URDF, so dropping them changes no dynamics.

World frame: the workspace's. The robot's URDF root stands at its ``[base]`` there: in the MuJoCo
models (``placed_spec``), in pinocchio's (``load_pinocchio_model``) and in the viewer's URDF.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import sys
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from lfp_baxter.core.atomic_files import atomic_path, write_text_atomic
from lfp_baxter.robots.cache import cache_dir
from lfp_baxter.robots.description import RobotDescription

__all__ = ["Visual", "clear_mesh_cache", "fingerprint", "load_arm_model", "load_pinocchio_model", "mesh_cache_dir",
           "in_example_robot_data", "mesh_fingerprint", "mesh_names", "mujoco_urdf", "placed_spec", "urdf_limits",
           "urdf_path", "visuals"]

_CONVERTER_VERSION = "1"  # bump to force regeneration of the mesh cache
_PACKAGE = "package://"
_ERD_PACKAGE = "package://example-robot-data/robots/"
_MUJOCO_MESHES = (".stl", ".obj")  # MuJoCo reads these as they are


def in_example_robot_data(subpath: str) -> Path:
    """``subpath`` inside example-robot-data's robots/ folder (imported here: the bridge's
    workstation plans with the shipped limits table, without the URDF's package)."""
    import example_robot_data

    try:
        return Path(example_robot_data.getModelPath(subpath)) / subpath
    except OSError:
        raise FileNotFoundError(f"{subpath} is not in example-robot-data") from None


def urdf_path(robot: RobotDescription) -> Path:
    """The robot's URDF: ``urdf`` inside example-robot-data (or an absolute path, a test's)."""
    if Path(robot.urdf).is_absolute():
        return Path(robot.urdf)
    try:
        return in_example_robot_data(robot.urdf)
    except FileNotFoundError as error:
        raise FileNotFoundError(f"{robot.robot_file}: urdf {robot.urdf!r}: {error}") from None


def _mesh_path(robot: RobotDescription, filename: str) -> Path:
    for prefix in (_ERD_PACKAGE, _PACKAGE):  # a package is a folder of example-robot-data's robots/
        if filename.startswith(prefix):
            return in_example_robot_data(filename[len(prefix):])
    path = Path(filename)
    return path if path.is_absolute() else urdf_path(robot).parent / path


def _visual_root(robot: RobotDescription) -> ET.Element:
    root = ET.parse(urdf_path(robot)).getroot()
    for link in root.iter("link"):
        for collision in link.findall("collision"):
            link.remove(collision)
    return root


def _meshes(root: ET.Element) -> list[ET.Element]:
    return list(root.iter("mesh"))


@lru_cache(maxsize=8)
def mesh_names(robot: RobotDescription) -> dict[str, str]:
    """Each mesh filename of the URDF -> its converted file's name in the cache (the path below
    the meshes' common folder, separators as ``__``)."""
    files = {m.get("filename"): _mesh_path(robot, m.get("filename")) for m in _meshes(_visual_root(robot))}
    if not files:
        return {}
    common = Path(os.path.commonpath([str(p.parent) for p in files.values()]))
    names = {}
    for filename, path in files.items():
        rel = path.relative_to(common)
        if path.suffix.lower() not in _MUJOCO_MESHES:
            rel = rel.with_suffix(".stl")
        names[filename] = str(rel).replace(os.sep, "__")
    return names


def _convert_mesh(source: Path, target: Path) -> None:
    with atomic_path(target) as tmp:  # a killed conversion never leaves a half-written mesh
        if source.suffix.lower() in _MUJOCO_MESHES:
            shutil.copyfile(source, tmp)
            return
        import trimesh  # only needed when the cache is built

        trimesh.load(str(source), force="mesh").export(tmp, file_type="stl")


def _cache_folder(robot: RobotDescription) -> Path:
    return cache_dir() / f"{robot.name}_meshes"


def mesh_cache_dir(robot: RobotDescription) -> Path:
    """Convert the visual meshes for MuJoCo once; return the folder that holds them."""
    stamp_text = f"{_CONVERTER_VERSION}:{urdf_path(robot).stat().st_mtime_ns}"
    mesh_dir = _cache_folder(robot)
    stamp = mesh_dir / "STAMP"
    if stamp.exists() and stamp.read_text() == stamp_text:
        return mesh_dir
    mesh_dir.mkdir(parents=True, exist_ok=True)
    names = mesh_names(robot)
    meshes = sorted({(_mesh_path(robot, f), name) for f, name in names.items()})
    for index, (source, name) in enumerate(meshes, 1):
        if not source.is_file():
            raise FileNotFoundError(f"{urdf_path(robot)} names a mesh that is not there: {source}")
        target = mesh_dir / name
        if not target.exists():
            # Only the first run on a machine does this (about half a minute): say so.
            print(f"robot model: converting {robot.name}'s mesh {index}/{len(meshes)} ({source.name}) into {mesh_dir}",
                  file=sys.stderr, flush=True)
            _convert_mesh(source, target)
    write_text_atomic(stamp, stamp_text)
    return mesh_dir


@lru_cache(maxsize=8)
def mujoco_urdf(robot: RobotDescription) -> str:
    """The robot's URDF rewritten for MuJoCo's importer (converted meshes, massless frames kept)."""
    mesh_dir = mesh_cache_dir(robot)
    names = mesh_names(robot)
    root = _visual_root(robot)
    for mesh in _meshes(root):
        mesh.set("filename", names[mesh.get("filename")])
    # fusestatic="false" keeps massless frames such as Baxter's right_gripper as bodies.
    extension = ET.SubElement(root, "mujoco")
    ET.SubElement(extension, "compiler", meshdir=str(mesh_dir), balanceinertia="true", discardvisual="false",
                  fusestatic="false")
    return ET.tostring(root, encoding="unicode")


def placed_spec(robot: RobotDescription):
    """A ``mujoco.MjSpec`` of the robot's URDF with its root at ``[base]`` in the world."""
    import mujoco

    spec = mujoco.MjSpec.from_string(mujoco_urdf(robot))
    base = robot.base
    if not base.is_identity:
        rotation, quaternion = base.rotation, base.quaternion
        for body in spec.worldbody.bodies:  # the URDF's root link (and anything fixed to the world)
            moved = np.zeros(4)
            mujoco.mju_mulQuat(moved, quaternion, np.asarray(body.quat, dtype=float))
            body.pos = rotation @ np.asarray(body.pos, dtype=float) + np.asarray(base.position_m)
            body.quat = moved
        for geom in spec.worldbody.geoms:
            moved = np.zeros(4)
            mujoco.mju_mulQuat(moved, quaternion, np.asarray(geom.quat, dtype=float))
            geom.pos = rotation @ np.asarray(geom.pos, dtype=float) + np.asarray(base.position_m)
            geom.quat = moved
    return spec


def load_arm_model(robot: RobotDescription, arm_joints: tuple[str, ...] | None = None):
    """A MuJoCo model of the robot at its base in which only ``arm_joints`` (default: its arm)
    move, for IK and planning.

    Every other joint is removed (its bodies stay, fixed at the joint's zero); the arm's
    kinematics do not depend on them, so IK on this small model holds for the full robot.
    """
    arm_joints = tuple(robot.arm_joints if arm_joints is None else arm_joints)
    spec = placed_spec(robot)
    for equality in list(spec.equalities):
        spec.delete(equality)  # mimic constraints may refer to removed joints
    for joint in list(spec.joints):
        if joint.name not in arm_joints:
            spec.delete(joint)
    model = spec.compile()
    names = tuple(model.joint(i).name for i in range(model.njnt))
    if names != arm_joints:
        raise RuntimeError(f"{robot.name}'s arm model joints {names} differ from {arm_joints}")
    return model


def load_pinocchio_model(robot: RobotDescription):
    """pinocchio's model of the same URDF, its root at ``[base]`` in the world."""
    import pinocchio

    model = pinocchio.buildModelFromUrdf(str(urdf_path(robot)))
    base = robot.base
    if not base.is_identity:
        placement = pinocchio.SE3(base.rotation, np.asarray(base.position_m, dtype=float))
        for joint in range(1, model.njoints):
            if model.parents[joint] == 0:
                model.jointPlacements[joint] = placement * model.jointPlacements[joint]
        for index in range(model.nframes):
            frame = model.frames[index]
            if frame.parentJoint == 0:
                frame.placement = placement * frame.placement
                model.frames[index] = frame
    return model


@dataclass(frozen=True)
class Visual:
    """One ``<visual>`` of the URDF: what is drawn for a link, and where in the link's frame."""

    link: str
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float]
    kind: str  # "mesh", "box", "cylinder" or "sphere"
    size: tuple[float, ...]  # mesh scale (3), box size (3), cylinder (radius, length), sphere (radius,)
    mesh_file: Path | None = None  # the converted mesh (the same file MuJoCo renders)


def _numbers(text: str | None, default: tuple[float, ...]) -> tuple[float, ...]:
    return tuple(float(v) for v in text.split()) if text else default


def visuals(robot: RobotDescription) -> list[Visual]:
    """Every visual element of the robot's URDF, meshes resolved to the converted files."""
    mesh_dir = mesh_cache_dir(robot)
    names = mesh_names(robot)
    found = []
    for link in _visual_root(robot).iter("link"):
        for visual in link.findall("visual"):
            origin = visual.find("origin")
            xyz = _numbers(origin.get("xyz") if origin is not None else None, (0.0, 0.0, 0.0))
            rpy = _numbers(origin.get("rpy") if origin is not None else None, (0.0, 0.0, 0.0))
            shape = visual.find("geometry")[0]
            name = link.get("name")
            if shape.tag == "mesh":
                found.append(Visual(name, xyz, rpy, "mesh", _numbers(shape.get("scale"), (1.0, 1.0, 1.0)),
                                    mesh_dir / names[shape.get("filename")]))
            elif shape.tag == "box":
                found.append(Visual(name, xyz, rpy, "box", _numbers(shape.get("size"), ())))
            elif shape.tag == "cylinder":
                found.append(Visual(name, xyz, rpy, "cylinder", (float(shape.get("radius")), float(shape.get("length")))))
            elif shape.tag == "sphere":
                found.append(Visual(name, xyz, rpy, "sphere", (float(shape.get("radius")),)))
            else:
                raise ValueError(f"{urdf_path(robot)}: link {name} has an unknown visual <{shape.tag}>")
    return found


def mesh_fingerprint(robot: RobotDescription) -> str:
    """Short digest of the URDF, so derived artefacts can tell which model made them."""
    return hashlib.sha256(urdf_path(robot).read_bytes()).hexdigest()[:12]


def fingerprint(robot: RobotDescription) -> str:
    """Short digest of the robot: its URDF and its description (base, IK frame, postures...)."""
    digest = hashlib.sha256(urdf_path(robot).read_bytes() + robot.robot_file.read_bytes())
    return digest.hexdigest()[:12]


def clear_mesh_cache(robot: RobotDescription) -> None:
    shutil.rmtree(_cache_folder(robot), ignore_errors=True)
    mujoco_urdf.cache_clear()
    mesh_names.cache_clear()


def urdf_limits(robot: RobotDescription, joints: tuple[str, ...] | None = None) -> dict[str, tuple[float, float, float]]:
    """The URDF's (lower, upper, velocity) of ``joints`` (default: the arm's), as it states them."""
    joints = tuple(robot.arm_joints if joints is None else joints)
    limits = {}
    for joint in ET.parse(urdf_path(robot)).getroot().iter("joint"):
        limit = joint.find("limit")
        if joint.get("name") in joints and limit is not None:
            limits[joint.get("name")] = tuple(float(limit.get(k, "nan")) for k in ("lower", "upper", "velocity"))
    missing = sorted(set(joints) - set(limits))
    if missing:
        raise KeyError(f"{urdf_path(robot)} gives no limits for {missing}")
    return {j: limits[j] for j in joints}
