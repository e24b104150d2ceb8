"""A robot's URDF for viewers (Rerun's URDF loader): simplified meshes, its root at ``[base]``."""

from __future__ import annotations

import hashlib
import math
import xml.etree.ElementTree as ET
from pathlib import Path

from lfp_baxter.core.atomic_files import atomic_path, write_text_atomic
from lfp_baxter.robots import robot_model
from lfp_baxter.robots.description import RobotDescription
from lfp_baxter.robots.mesh_simplification import METHOD_VERSION, cluster_vertices

__all__ = ["VIEWER_MESH_CELL_M", "viewer_urdf_path"]

#: The viewer's meshes are simplified by merging vertices within cells this big: Baxter's 260k
#: triangles (13 MB) become about 63k, which every recording carries once.
VIEWER_MESH_CELL_M = 0.008
WORLD_LINK = "world"  # the link a placed robot's root hangs from (the viewer's world frame)


def _simplified(source: Path, target: Path, cell: float) -> None:
    """Vertex clustering (``lfp_baxter.robots.mesh_simplification``), written as glTF binary."""
    import trimesh

    mesh = trimesh.load(str(source), force="mesh")
    vertices, faces = cluster_vertices(mesh.vertices, mesh.faces, cell)
    # glTF binary: indexed, a third of the size of STL's three vertices per triangle
    with atomic_path(target) as tmp:
        trimesh.Trimesh(vertices, faces, process=False).export(tmp, file_type="glb")


def _root_link(root: ET.Element) -> str:
    children = {j.find("child").get("link") for j in root.findall("joint")}
    roots = [link.get("name") for link in root.iter("link") if link.get("name") not in children]
    if len(roots) != 1:
        raise ValueError(f"a URDF has one root link, this one {roots}")
    return roots[0]


def _place(root: ET.Element, robot: RobotDescription) -> None:
    """Hang the URDF's root from a ``world`` link at the robot's base."""
    top = _root_link(root)
    ET.SubElement(root, "link", name=WORLD_LINK)
    joint = ET.SubElement(root, "joint", name=f"{WORLD_LINK}_to_{top}", type="fixed")
    x, y, z = robot.base.position_m
    ET.SubElement(joint, "origin", xyz=f"{x:g} {y:g} {z:g}", rpy=f"0 0 {math.radians(robot.base.yaw_deg):.12g}")
    ET.SubElement(joint, "parent", link=WORLD_LINK)
    ET.SubElement(joint, "child", link=top)


def viewer_urdf_path(robot: RobotDescription) -> Path:
    """The URDF rewritten for viewers: absolute paths to simplified copies of the converted
    meshes (clustered at ``VIEWER_MESH_CELL_M``), no collision elements, the root at the robot's base. Cached
    beside the meshes and rewritten when they change."""
    mesh_dir = robot_model.mesh_cache_dir(robot)
    viewer_dir = mesh_dir / f"viewer-{VIEWER_MESH_CELL_M * 1000:g}mm-v{METHOD_VERSION}"
    viewer_dir.mkdir(exist_ok=True)
    root = ET.parse(robot_model.urdf_path(robot)).getroot()
    for link in root.iter("link"):
        for collision in link.findall("collision"):
            link.remove(collision)
    names = robot_model.mesh_names(robot)
    for mesh in root.iter("mesh"):
        name = names[mesh.get("filename")]
        target = viewer_dir / Path(name).with_suffix(".glb")
        if not target.exists():
            _simplified(mesh_dir / name, target, VIEWER_MESH_CELL_M)
        mesh.set("filename", str(target))
    if not robot.base.is_identity:
        _place(root, robot)
    text = ET.tostring(root, encoding="unicode")
    # One file per placement: the same robot placed elsewhere (a test's) never rewrites another's.
    placed = "" if robot.base.is_identity else "_" + hashlib.sha256(repr(robot.base).encode()).hexdigest()[:8]
    urdf = viewer_dir / f"{robot.name}{placed}_viewer.urdf"
    if not urdf.exists() or urdf.read_text() != text:
        write_text_atomic(urdf, text)  # a reader never sees half a URDF
    return urdf
