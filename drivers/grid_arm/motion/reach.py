"""How well a robot reaches its grid: every cell's hover, grasp and place points solved as the
pick-and-place planner solves them (``PickPlacePlanner.gripper_point``, the hover from the IK
posture, the grasp and the place seeded from the hover), with each solution's distance to the
URDF's joint limits and its TCP error.

No rendering and no physics: the robot's arm model and its IK only, so a test can hold every
robot of the catalogue to it in seconds (``bench/bench_reach.py`` prints it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lfp_baxter.core.errors import MotionError
from lfp_baxter.core.grid import GRID, Cell
from lfp_baxter.drivers.grid_arm.motion.ik import ArmIK
from lfp_baxter.drivers.grid_arm.motion.pick_place import GraspGeometry
from lfp_baxter.robots.description import RobotDescription
from lfp_baxter.robots.robot_model import load_arm_model

__all__ = ["POINTS", "PointReach", "GridReach", "grid_reach"]

POINTS = ("hover", "grasp", "place")  # the hover first: the other two are seeded from it


@dataclass(frozen=True)
class PointReach:
    cell: Cell
    point: str  # one of POINTS
    reached: bool
    margin_rad: float  # the solution's smallest distance to a joint limit (nan: not reached)
    tightest_joint: str  # the joint nearest its limit ("" : not reached)
    error_m: float  # the TCP's distance from its target (nan: not reached)


@dataclass(frozen=True)
class GridReach:
    robot: str
    points: tuple[PointReach, ...]

    @property
    def unreached(self) -> tuple[PointReach, ...]:
        return tuple(p for p in self.points if not p.reached)

    @property
    def tightest(self) -> PointReach:
        """The reached point nearest a joint limit."""
        reached = [p for p in self.points if p.reached]
        if not reached:
            raise ValueError(f"{self.robot} reaches none of its grid's points")
        return min(reached, key=lambda p: p.margin_rad)

    @property
    def worst_error_m(self) -> float:
        return max((p.error_m for p in self.points if p.reached), default=float("nan"))


def grid_reach(robot: RobotDescription, workspace=None, geometry: GraspGeometry | None = None,
               cells=None) -> GridReach:
    """Every cell's (default: all of the grid's) hover, grasp and place on ``robot``'s arm, at its
    own workspace (default: the robot's) and the planner's heights (``geometry``)."""
    workspace = workspace if workspace is not None else robot.workspace()
    geometry = geometry or GraspGeometry.for_workspace(workspace)  # the planner's heights on this table
    model = load_arm_model(robot)
    ik = ArmIK.for_robot(robot, model)
    lower, upper = model.jnt_range[:, 0], model.jnt_range[:, 1]
    names = [model.joint(i).name for i in range(model.njnt)]
    heights = {"hover": geometry.hover_height, "grasp": geometry.grasp_height, "place": geometry.place_height}
    points = []
    for cell in (GRID.cells() if cells is None else cells):
        x, y = workspace.cell_centre_xy(cell)
        hover_q = None
        for name in POINTS:
            target = np.array([x, y, workspace.table_top_z + heights[name]])
            try:
                q = ik.solve(target, seed=hover_q)
            except MotionError:
                points.append(PointReach(cell, name, False, float("nan"), "", float("nan")))
                continue
            if name == "hover":
                hover_q = q
            pose = ik.forward(q)
            tcp = pose.translation() + pose.rotation().as_matrix() @ ik.tcp_offset
            room = np.minimum(q - lower, upper - q)
            k = int(np.argmin(room))
            points.append(PointReach(cell, name, True, float(room[k]), names[k], float(np.linalg.norm(tcp - target))))
    return GridReach(robot.name, tuple(points))
