"""robots/viewer_urdf.py: the recordings' URDF, simplified meshes, the root at the robot's base."""

import math
import xml.etree.ElementTree as ET

import pytest

from lfp_baxter.robots.description import load_robot
from lfp_baxter.robots.viewer_urdf import WORLD_LINK, viewer_urdf_path


def test_baxters_viewer_urdf_hangs_from_its_own_root_and_points_at_glb_meshes():
    root = ET.parse(viewer_urdf_path(load_robot())).getroot()
    assert WORLD_LINK not in {link.get("name") for link in root.iter("link")}  # its base is the world frame
    meshes = [m.get("filename") for m in root.iter("mesh")]
    assert meshes and all(name.endswith(".glb") and name.startswith("/") for name in meshes)
    assert not list(root.iter("collision"))


def test_a_placed_robot_hangs_from_the_world_at_its_base(tmp_path):
    from tests.support.moved_robot import moved_baxter

    moved = moved_baxter(tmp_path, (0.1, -0.05, 0.0), 30.0)
    path = viewer_urdf_path(moved)
    assert path != viewer_urdf_path(load_robot())  # never the unmoved robot's file
    root = ET.parse(path).getroot()
    joint = next(j for j in root.findall("joint") if j.find("parent").get("link") == WORLD_LINK)
    assert joint.get("type") == "fixed" and joint.find("child").get("link") == "base"
    origin = joint.find("origin")
    assert [float(v) for v in origin.get("xyz").split()] == [0.1, -0.05, 0.0]
    assert [float(v) for v in origin.get("rpy").split()] == pytest.approx([0.0, 0.0, math.radians(30.0)])
