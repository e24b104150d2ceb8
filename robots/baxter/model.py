"""Baxter as shipped by example-robot-data, made loadable by MuJoCo.

MuJoCo reads neither COLLADA (.DAE) meshes nor ``package://`` paths, so the visual meshes are
converted once to STL (trimesh + pycollada) into the cache folder (``lfp_baxter.robots.cache``) and the URDF is
rewritten to point at them. The cache is regenerated whenever it is missing or was written by an
older converter; it is never committed.

Collision elements are dropped for MuJoCo: the arm does not collide with anything in this scene
(the puck is carried by a weld, see drivers/mujoco_sim), so they would only cost physics time.
Inertials come from the URDF, so dropping them changes no dynamics.

The world frame of every scene built on this model is Baxter's ``base`` frame, as in pinocchio.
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

RIGHT_ARM_JOINTS: tuple[str, ...] = tuple(
    f"right_{name}" for name in ("s0", "s1", "e0", "e1", "w0", "w1", "w2")
)
LEFT_ARM_JOINTS: tuple[str, ...] = tuple(name.replace("right_", "left_") for name in RIGHT_ARM_JOINTS)
GRIPPER_FRAMES = ("right_gripper", "left_gripper")

#: Height of Baxter's base frame above the floor on its pedestal.
BASE_HEIGHT_M = 0.93

#: The arms' joint limits as the URDF gives them, shipped as a table (see the file).
ARM_LIMITS_FILE = Path(__file__).with_name("arm_limits.toml")

_CONVERTER_VERSION = "1"  # bump to force regeneration of the mesh cache


def description_dir() -> Path:
    import example_robot_data  # here: the bridge's workstation plans with ARM_LIMITS_FILE, without the URDF

    root = Path(example_robot_data.getModelPath("baxter_description/urdf/baxter.urdf"))
    return root / "baxter_description"


def urdf_path() -> Path:
    return description_dir() / "urdf" / "baxter.urdf"


def _package_to_path(filename: str) -> Path:
    prefix = "package://example-robot-data/robots/baxter_description/"
    if not filename.startswith(prefix):
        raise ValueError(f"unexpected mesh path in Baxter URDF: {filename}")
    return description_dir() / filename[len(prefix) :]


def _stl_name(dae: Path) -> str:
    rel = dae.relative_to(description_dir() / "meshes")
    return str(rel.with_suffix(".stl")).replace(os.sep, "__")


def _convert_mesh(dae: Path, stl: Path) -> None:
    import trimesh  # only needed when the cache is built

    mesh = trimesh.load(str(dae), force="mesh")
    with atomic_path(stl) as tmp:  # a killed conversion never leaves a half-written mesh
        mesh.export(tmp, file_type="stl")


def _visual_meshes(root: ET.Element) -> list[ET.Element]:
    return [m for m in root.iter("mesh") if m.get("filename", "").lower().endswith(".dae")]


def mesh_cache_dir() -> Path:
    """Convert the visual DAE meshes to STL once; return the folder that holds them."""
    stamp_text = f"{_CONVERTER_VERSION}:{urdf_path().stat().st_mtime_ns}"
    mesh_dir = cache_dir() / "baxter_meshes"
    stamp = mesh_dir / "STAMP"
    if stamp.exists() and stamp.read_text() == stamp_text:
        return mesh_dir
    mesh_dir.mkdir(parents=True, exist_ok=True)
    root = _strip_collisions(ET.parse(urdf_path()).getroot())
    meshes = sorted({_package_to_path(m.get("filename")) for m in _visual_meshes(root)})
    for index, dae in enumerate(meshes, 1):
        target = mesh_dir / _stl_name(dae)
        if not target.exists():
            # Only the first run on a machine does this (about half a minute): say so.
            print(f"robot model: converting Baxter's mesh {index}/{len(meshes)} ({dae.name}) into {mesh_dir}",
                  file=sys.stderr, flush=True)
            _convert_mesh(dae, target)
    write_text_atomic(stamp, stamp_text)
    return mesh_dir


def _strip_collisions(root: ET.Element) -> ET.Element:
    for link in root.iter("link"):
        for collision in link.findall("collision"):
            link.remove(collision)
    return root


@lru_cache(maxsize=1)
def mujoco_urdf() -> str:
    """The Baxter URDF rewritten for MuJoCo's importer (STL meshes, gripper frames kept)."""
    mesh_dir = mesh_cache_dir()
    root = _strip_collisions(ET.parse(urdf_path()).getroot())
    for mesh in _visual_meshes(root):
        mesh.set("filename", _stl_name(_package_to_path(mesh.get("filename"))))
    # fusestatic="false" keeps massless frames such as right_gripper as bodies.
    extension = ET.SubElement(root, "mujoco")
    ET.SubElement(
        extension,
        "compiler",
        meshdir=str(mesh_dir),
        balanceinertia="true",
        discardvisual="false",
        fusestatic="false",
    )
    return ET.tostring(root, encoding="unicode")


#: The viewer's meshes are simplified by merging vertices within cells this big: 260k triangles
#: (13 MB) become about 63k, which every recording carries once.
VIEWER_MESH_CELL_M = 0.008


def _simplified(stl: Path, target: Path, cell: float) -> None:
    """Vertex clustering: snap vertices to a ``cell`` grid, merge each cluster to its mean, drop
    the triangles that collapse. Crude but enough for a debugging view of the arm."""
    import trimesh

    mesh = trimesh.load(str(stl), force="mesh")
    _, cluster = np.unique(np.round(mesh.vertices / cell), axis=0, return_inverse=True)
    cluster = cluster.ravel()
    counts = np.bincount(cluster)
    vertices = np.column_stack([np.bincount(cluster, weights=mesh.vertices[:, k]) for k in range(3)]) / counts[:, None]
    faces = cluster[mesh.faces]
    keep = (faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2]) & (faces[:, 0] != faces[:, 2])
    # glTF binary: indexed, a third of the size of STL's three vertices per triangle
    with atomic_path(target) as tmp:
        trimesh.Trimesh(vertices, faces[keep], process=False).export(tmp, file_type="glb")


def viewer_urdf_path() -> Path:
    """The URDF rewritten for viewers (Rerun's URDF loader): absolute paths to simplified copies
    of the STL meshes (``VIEWER_MESH_CELL_M``), no collision elements. Cached beside the meshes
    and rewritten when they change."""
    mesh_dir = mesh_cache_dir()
    viewer_dir = mesh_dir / f"viewer-{VIEWER_MESH_CELL_M * 1000:g}mm"
    viewer_dir.mkdir(exist_ok=True)
    root = _strip_collisions(ET.parse(urdf_path()).getroot())
    for mesh in _visual_meshes(root):
        name = _stl_name(_package_to_path(mesh.get("filename")))
        target = viewer_dir / Path(name).with_suffix(".glb")
        if not target.exists():
            _simplified(mesh_dir / name, target, VIEWER_MESH_CELL_M)
        mesh.set("filename", str(target))
    text = ET.tostring(root, encoding="unicode")
    urdf = viewer_dir / "baxter_viewer.urdf"
    if not urdf.exists() or urdf.read_text() != text:
        write_text_atomic(urdf, text)  # a reader never sees half a URDF
    return urdf


def load_pinocchio_model():
    """pinocchio's model of the same URDF (19 joints: head pan, 7 per arm, 2 fingers each)."""
    import pinocchio

    return pinocchio.buildModelFromUrdf(str(urdf_path()))


@dataclass(frozen=True)
class Visual:
    """One ``<visual>`` of the URDF: what is drawn for a link, and where in the link's frame."""

    link: str
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float]
    kind: str  # "mesh", "box", "cylinder" or "sphere"
    size: tuple[float, ...]  # mesh scale (3), box size (3), cylinder (radius, length), sphere (radius,)
    mesh_file: Path | None = None  # the converted STL (the same file MuJoCo renders)


def _numbers(text: str | None, default: tuple[float, ...]) -> tuple[float, ...]:
    return tuple(float(v) for v in text.split()) if text else default


def visuals() -> list[Visual]:
    """Every visual element of Baxter's URDF, meshes resolved to the converted STL files."""
    mesh_dir = mesh_cache_dir()
    found = []
    for link in ET.parse(urdf_path()).getroot().iter("link"):
        for visual in link.findall("visual"):
            origin = visual.find("origin")
            xyz = _numbers(origin.get("xyz") if origin is not None else None, (0.0, 0.0, 0.0))
            rpy = _numbers(origin.get("rpy") if origin is not None else None, (0.0, 0.0, 0.0))
            shape = visual.find("geometry")[0]
            if shape.tag == "mesh":
                stl = mesh_dir / _stl_name(_package_to_path(shape.get("filename")))
                found.append(Visual(link.get("name"), xyz, rpy, "mesh", _numbers(shape.get("scale"), (1.0, 1.0, 1.0)), stl))
            elif shape.tag == "box":
                found.append(Visual(link.get("name"), xyz, rpy, "box", _numbers(shape.get("size"), ())))
            elif shape.tag == "cylinder":
                found.append(Visual(link.get("name"), xyz, rpy, "cylinder",
                                    (float(shape.get("radius")), float(shape.get("length")))))
            elif shape.tag == "sphere":
                found.append(Visual(link.get("name"), xyz, rpy, "sphere", (float(shape.get("radius")),)))
            else:
                raise ValueError(f"Baxter URDF: link {link.get('name')} has an unknown visual <{shape.tag}>")
    return found


def mesh_fingerprint() -> str:
    """Short digest of the URDF, so derived artefacts can tell which model made them."""
    return hashlib.sha256(urdf_path().read_bytes()).hexdigest()[:12]


def clear_mesh_cache() -> None:
    shutil.rmtree(cache_dir() / "baxter_meshes", ignore_errors=True)
    mujoco_urdf.cache_clear()


def load_arm_model(arm_joints: tuple[str, ...] = RIGHT_ARM_JOINTS):
    """A MuJoCo model of Baxter in which only ``arm_joints`` move (for IK and planning).

    Every other joint is removed (its bodies stay, fixed at the joint's zero); the arm's
    kinematics do not depend on them, so IK on this small model holds for the full robot.
    """
    import mujoco

    spec = mujoco.MjSpec.from_string(mujoco_urdf())
    for equality in list(spec.equalities):
        spec.delete(equality)  # the finger mimic constraints refer to removed joints
    for joint in list(spec.joints):
        if joint.name not in arm_joints:
            spec.delete(joint)
    model = spec.compile()
    names = tuple(model.joint(i).name for i in range(model.njnt))
    if names != tuple(arm_joints):
        raise RuntimeError(f"arm model joints {names} differ from {tuple(arm_joints)}")
    return model


def shipped_arm_limits(joints: tuple[str, ...] = RIGHT_ARM_JOINTS) -> dict[str, tuple[float, float, float]]:
    """The URDF's (lower, upper, velocity) limits of ``joints`` from ``ARM_LIMITS_FILE``: no URDF
    or MuJoCo needed."""
    import tomllib

    table = tomllib.loads(ARM_LIMITS_FILE.read_text())
    missing = sorted(set(joints) - set(table))
    if missing:
        raise KeyError(f"{ARM_LIMITS_FILE} gives no limits for {missing}")
    return {joint: tuple(float(x) for x in table[joint]) for joint in joints}


def urdf_velocity_limits(joints: tuple[str, ...]) -> dict[str, float]:
    """Joint velocity limits (rad/s) as the URDF states them."""
    root = ET.parse(urdf_path()).getroot()
    limits = {}
    for joint in root.iter("joint"):
        limit = joint.find("limit")
        if joint.get("name") in joints and limit is not None:
            limits[joint.get("name")] = float(limit.get("velocity"))
    missing = set(joints) - set(limits)
    if missing:
        raise KeyError(f"the Baxter URDF gives no velocity limit for {sorted(missing)}")
    return limits
