"""Baxter's ``collision_model.toml``, generated from its URDF (example-robot-data) by the
catalogue's generator (robots/collision_model_build.py) with Baxter's own choices
(robots/baxter/collision_model_build.toml): ``python -m lfp_baxter.robots.baxter.collision_model_build
[--check]``, the same as ``python -m lfp_baxter.robots.collision_model_build --robot baxter``.

What comes from where:

* each arm joint's origin and axis: the URDF's ``<joint>`` elements, the fixed joints between
  two revolute ones folded into the next origin;
* each arm link's capsules: its URDF collision cylinders (radius r, length L along z) as
  capsules with the same axis segment and radius, folded into the frame of the revolute joint
  the link rides on. The cylinders' end caps make neighbouring links overlap; those pairs are
  ignored (below);
* the gripper: the URDF's collision boxes of the fingers, wide open and closed, enclosed by one
  capsule from the gripper's base to the ``<side>_gripper`` frame (between the finger tips, the
  point every grasp is planned for); the gripper's base cylinder (across the fingers) as a capsule;
* the body: the torso's and the pedestal's collision meshes cut in bands of height, each band
  enclosed by a capsule (the build file's ``band``), its radius the farthest vertex in the band;
  the head's two collision spheres as one capsule;
* ignored pairs: every pair of an arm's capsules, or of an arm's and the body's, that random
  configurations find in contact nearly always (neighbours along the arm, whose capsules overlap
  at the joint between them); and the shoulder's capsules that lie on the axis of s0 or s1 (they
  move only as s0 turns the shoulder about the mount) against the body's, in which the arm is
  mounted: the URDF's limits of s0 keep the real links apart.
"""

from __future__ import annotations

import sys

from lfp_baxter.robots.collision_model_build import main as build_main

ROBOT = "baxter"


def main(argv: list[str] | None = None) -> int:
    return build_main(argv, robot=ROBOT)


if __name__ == "__main__":
    sys.exit(main())
