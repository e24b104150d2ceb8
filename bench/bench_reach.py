"""How well a robot of the catalogue reaches its grid top-down: every cell's hover, grasp and place
solved as the planner solves them, the room left to the joint limits, the IK's error, and how far
the grid's edge cells could be pushed further out before the IK fails.

    python bench/bench_reach.py --robot panda [--edge-step-mm 1] [--no-write]

The solutions: ``drivers/grid_arm/motion/reach.py`` (the robot's own arm model, IK, workspace and
``GraspGeometry``; no rendering). The edge: each cell of the grid's border moved outward (away
from the base for the far row and the side columns, toward it for the near row) by bisection,
to ``--edge-step-mm``, 12 cm at most, until its hover or grasp is out of reach. Writes the
"Reach: ROBOT" section of docs/benchmarks.md.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from bench.report import machine, write_section  # noqa: E402
from lfp_baxter.core.grid import GRID, Cell  # noqa: E402
from lfp_baxter.drivers.grid_arm.motion.reach import POINTS, grid_reach  # noqa: E402
from lfp_baxter.robots.description import load_robot, robot_names  # noqa: E402

EDGE_MAX_M = 0.12


def edge_cells() -> list[Cell]:
    return [c for c in GRID.cells() if c.x in (0, GRID.columns - 1) or c.y in (0, GRID.rows - 1)]


def edge_room_m(robot, workspace, cell: Cell, step_m: float) -> float:
    """How far ``cell`` can move outward (metres, up to EDGE_MAX_M) with its hover and grasp still
    reached; 0 if they are not reached where they are."""
    base = np.array(robot.base.position_m[:2])
    xy = workspace.cell_centre_xy(cell)
    radial = (xy - base) / np.linalg.norm(xy - base)
    outward = -radial if cell.y == 0 else radial  # the near row: toward the robot's feet

    def reached(d: float) -> bool:
        shifted = dataclasses.replace(workspace, grid_centre_xy=workspace.grid_centre_xy + d * outward)
        result = grid_reach(robot, workspace=shifted, cells=[cell])
        return not any(p.point in ("hover", "grasp") for p in result.unreached)

    if not reached(0.0):
        return 0.0
    lo, hi = 0.0, EDGE_MAX_M
    if reached(hi):
        return hi
    while hi - lo > step_m:
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if reached(mid) else (lo, mid)
    return lo


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robot", default="baxter", choices=robot_names(), help="a robot of the catalogue")
    parser.add_argument("--edge-step-mm", type=float, default=1.0, help="the edge search's resolution")
    parser.add_argument("--no-write", action="store_true", help="print only")
    args = parser.parse_args()
    robot = load_robot(args.robot)
    workspace = robot.workspace()
    t0 = time.perf_counter()
    reach = grid_reach(robot, workspace)
    solve_s = time.perf_counter() - t0
    rows = []
    for point in POINTS:
        of = [p for p in reach.points if p.point == point and p.reached]
        tight = min(of, key=lambda p: p.margin_rad)
        rows.append(f"| {point} | {len(of)} of {len(list(GRID.cells()))} | {tight.margin_rad:.3f} "
                    f"({tight.tightest_joint}, cell {tight.cell.x},{tight.cell.y}) | "
                    f"{np.median([p.margin_rad for p in of]):.3f} | {max(p.error_m for p in of) * 1000:.3f} |")
    print(f"{args.robot}: grid solved in {solve_s:.1f} s; searching the edge ...", flush=True)
    room = sorted((edge_room_m(robot, workspace, c, args.edge_step_mm / 1000), c) for c in edge_cells())
    worst = ", ".join(f"{d * 1000:.0f} mm ({c.x},{c.y})" for d, c in room[:4])
    tightest = reach.tightest
    body = f"""
Written by `python bench/bench_reach.py --robot {args.robot}` on {machine()}: {robot.title}
(`robots/{args.robot}/`), its IK (`drivers/grid_arm/motion/ik.py`) on its arm model, the planner's
heights (`GraspGeometry`), each cell's hover solved from the IK posture, its grasp and place from the
hover (`drivers/grid_arm/motion/reach.py`). Margin: the solution's smallest distance to a URDF joint
limit (the IK keeps 0.02 rad itself); error: the TCP's distance from its target.

| point | reached | smallest margin (rad) | median margin (rad) | worst error (mm) |
|---|---|---|---|---|
{chr(10).join(rows)}

Unreached: {len(reach.unreached)}; the tightest point: {tightest.point} of cell ({tightest.cell.x}, {tightest.cell.y}),
{tightest.margin_rad:.3f} rad on {tightest.tightest_joint}. Solving the {len(reach.points)} points took {solve_s:.1f} s.
Room at the grid's edge (each border cell moved outward until its hover or grasp fails, to
{args.edge_step_mm:g} mm, at most {EDGE_MAX_M * 1000:.0f} mm): the least {worst}.
"""
    print(body)
    if not args.no_write:
        write_section(f"Reach: {args.robot}", body)
    return 0


if __name__ == "__main__":
    sys.exit(main())
