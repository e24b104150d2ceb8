"""Cost of model-based arm removal per 480 x 640 image, what it adds to one observation, and how
well the mask matches the renderer's.

    MUJOCO_GL=egl python bench/bench_arm_removal.py [--robot baxter] [--poses 40]

The arm of ``--robot`` (a robot of the catalogue) is posed where the driver's motions leave it
(the retract poses of evenly spread cells) and at random poses in view; for each, the silhouette
(pinocchio FK of the robot's URDF visuals, projection, rasterisation), the 2 px dilation and the
compositing are timed separately, then a whole ``observe()`` with removal against one with the
robot hidden by the renderer (the oracle). The silhouette (in the camera calibrated from the
image of the grid, as the driver uses it) is compared with MuJoCo's segmentation of the robot's
geoms in the same camera: intersection over union, and the robot's pixels the mask leaves
uncovered, as drawn and grown by the margin (what arm removal would leave of the arm). Writes the
"Arm removal" section of docs/benchmarks.md (Baxter's), "Arm removal: ROBOT" for another
(``--no-write``: print only). Run it alone: the machine has 2 cores.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import cv2  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from bench.report import machine, time_call, write_section  # noqa: E402
from lfp_baxter.calibration.perception.arm_removal import ArmRemover  # noqa: E402
from lfp_baxter.calibration.perception.robot_silhouette import RobotSilhouette  # noqa: E402
from lfp_baxter.drivers.mujoco_sim import MujocoSimDriver, SimConfig  # noqa: E402
from lfp_baxter.core.grid import GRID, Cell  # noqa: E402
from lfp_baxter.robots.description import DEFAULT_ROBOT, load_robot, robot_names  # noqa: E402
from lfp_baxter.robots.scene import GROUP_ROBOT, GROUP_WORLD  # noqa: E402


MIN_ROBOT_PX = 3000  # poses whose robot covers fewer pixels are timed but not compared


def section_title(robot: str) -> str:
    return "Arm removal" if robot == DEFAULT_ROBOT else f"Arm removal: {robot}"


class RobotSegmentation:
    """MuJoCo's own segmentation of the robot's geoms in the sim's camera (the mask's truth)."""

    def __init__(self, sim) -> None:
        self.sim = sim
        camera = sim.workspace.camera
        self.renderer = mujoco.Renderer(sim.scene.model, camera.height, camera.width)
        self.renderer.enable_segmentation_rendering()
        self.option = mujoco.MjvOption()
        self.option.geomgroup[:] = 0
        self.option.geomgroup[GROUP_WORLD] = self.option.geomgroup[GROUP_ROBOT] = 1
        self.robot_geoms = np.flatnonzero(sim.scene.model.geom_group == GROUP_ROBOT)

    def mask(self) -> np.ndarray:
        self.renderer.update_scene(self.sim.data, camera=self.sim.scene.camera, scene_option=self.option)
        seg = self.renderer.render()
        return (seg[:, :, 1] == mujoco.mjtObj.mjOBJ_GEOM) & np.isin(seg[:, :, 0], self.robot_geoms)

    def close(self) -> None:
        self.renderer.close()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robot", default=DEFAULT_ROBOT, choices=robot_names(), help="a robot of the catalogue")
    parser.add_argument("--poses", type=int, default=40, help="arm poses to time (half retract, half random)")
    parser.add_argument("--no-write", action="store_true", help="print only")
    parser.add_argument("--cell", type=float, default=None,
                        help="mask with the meshes clustered at this cell (m; 0: as the URDF ships them) instead "
                             "of robot.toml's [silhouette] cell_m; implies --no-write")
    args = parser.parse_args()
    cv2.setNumThreads(1)
    rows = {"silhouette": [], "dilate": [], "composite": [], "pixels": [], "iou": [], "missed": [], "missed_grown": []}
    observe = {"removed": [], "hidden": []}
    cells = [Cell(x, y) for y in range(0, GRID.rows, 2) for x in range(0, GRID.columns, 2)]
    cells = cells[:: max(1, len(cells) // (args.poses // 2))][: args.poses // 2]
    robot = load_robot(args.robot)
    if args.cell is not None:  # a candidate cell, tried: the robot's own file is not what is timed
        robot = dataclasses.replace(robot, silhouette_cell_m=args.cell or None)
        args.no_write = True
    with (MujocoSimDriver(SimConfig(robot=args.robot)) as sim,
          MujocoSimDriver(SimConfig(robot=args.robot, robot_images="hidden")) as oracle):
        remover = sim.perception.arm_remover
        if args.cell is not None:
            cal = sim.calibration
            remover = ArmRemover(RobotSilhouette(cal.info, cal.pose, sim.workspace.table_top_corners(), robot),
                                 cal.background, remover.margin_px)
        triangles = remover.silhouette.triangle_count
        meshes = ("meshes as the URDF ships them" if robot.silhouette_cell_m is None
                  else f"meshes clustered in {robot.silhouette_cell_m * 1000:g} mm cubes, robots/mesh_simplification.py")
        segmentation = RobotSegmentation(sim)
        rng = np.random.default_rng(0)
        untucked = np.array(robot.ik_posture)
        poses = []
        for cell in cells:
            sim.reset_puck(cell)
            poses.append(sim.arm_positions())
        while len(poses) < args.poses:
            poses.append(np.clip(untucked + rng.uniform(-0.7, 0.7, len(untucked)), sim.limits.lower, sim.limits.upper))
        for q in poses:
            for driver in (sim, oracle):
                driver.set_arm(q)
            joint_state = sim.read_joint_state()
            raw = sim.render("camera")
            silhouette = remover.silhouette.mask(joint_state)
            truth = segmentation.mask()
            if truth.sum() >= MIN_ROBOT_PX:  # the arm in view: a few pixels of a fingertip would say little
                rows["iou"].append(float((silhouette & truth).sum() / (silhouette | truth).sum()))
            rows["missed"].append(int((truth & ~silhouette).sum()))
            rows["missed_grown"].append(int((truth & ~remover.mask(joint_state)).sum()))
            rows["silhouette"].append(time_call(lambda: remover.silhouette.mask(joint_state), repeats=5))
            rows["dilate"].append(time_call(lambda: cv2.dilate(silhouette.view(np.uint8), remover._grow), repeats=5))
            mask = remover.mask(joint_state)

            def composite():
                out = raw.copy()
                out[mask] = remover.background[mask]

            rows["composite"].append(time_call(composite, repeats=5))
            rows["pixels"].append(int(silhouette.sum()))
            observe["removed"].append(time_call(sim.observe, repeats=3))
            observe["hidden"].append(time_call(oracle.observe, repeats=3))
        segmentation.close()
    total = np.array(rows["silhouette"]) + np.array(rows["dilate"]) + np.array(rows["composite"])
    med = {k: float(np.median(v)) for k, v in rows.items()}
    lines = [
        f"Written by `python bench/bench_arm_removal.py --robot {args.robot} --poses {args.poses}"
        f"{'' if args.cell is None else f' --cell {args.cell:g}'}` on {machine()} "
        f"(OpenCV on one thread, load average {os.getloadavg()[0]:.1f}), {robot.title}, "
        f"{len(poses)} arm poses ({len(cells)} retract poses of evenly spread cells, the rest random in view); "
        f"the robot covers {min(rows['pixels'])}-{max(rows['pixels'])} px (median {int(med['pixels'])}) of the "
        f"480 x 640 image; the silhouette draws {triangles} triangles ({meshes}). Median of 5 timed calls per pose, "
        "then median (and 90th percentile) over the poses.",
        "",
        "| step | median ms | p90 ms |",
        "|---|---|---|",
    ]
    for key, label in (("silhouette", "silhouette: FK, projection, rasterisation"), ("dilate", "dilate by 2 px"),
                       ("composite", "replace the masked pixels from the background")):
        lines.append(f"| {label} | {np.median(rows[key]):.1f} | {np.percentile(rows[key], 90):.1f} |")
    lines.append(f"| **arm removal per image** | **{np.median(total):.1f}** | {np.percentile(total, 90):.1f} |")
    lines += [
        "",
        "A whole `observe()` (render, read the joints, make the robot's image):",
        "",
        "| robot's image made by | median ms | p90 ms |",
        "|---|---|---|",
        f"| arm removal (default): render the camera's frame with the robot, remove the arm | "
        f"{np.median(observe['removed']):.1f} | {np.percentile(observe['removed'], 90):.1f} |",
        f"| the renderer hiding the robot (test oracle) | {np.median(observe['hidden']):.1f} | "
        f"{np.percentile(observe['hidden'], 90):.1f} |",
        "",
        "Rendering the robot is part of the difference: on this software renderer (llvmpipe) drawing the "
        "arm's triangles costs about as much as removing it again."
        + (" Here under 1 ms: the sim and the driver served the last frame and robot image again (an arm "
           "put at a pose and viewed repeatedly is an unchanged scene), so these rows time that cache, "
           "not a render." if np.median(observe["removed"]) < 1.0 else ""),
        "",
        f"The mask (undilated, the calibrated camera) against MuJoCo's segmentation of the robot, intersection "
        f"over union over the {len(rows['iou'])} poses where the robot covers >= {MIN_ROBOT_PX} px: median {np.median(rows['iou']):.4f}, worst {min(rows['iou']):.4f}. "
        f"The robot's pixels (MuJoCo's) outside the mask, over all {len(poses)} poses: as drawn median "
        f"{np.median(rows['missed']):.0f}, worst {max(rows['missed'])}; grown by the {remover.margin_px} px margin (the pixels "
        f"arm removal replaces) {sum(rows['missed_grown'])} in all.",
    ]
    body = "\n".join(lines)
    if not args.no_write:
        write_section(section_title(args.robot), body)
    print(body)
    return 0


if __name__ == "__main__":
    sys.exit(main())
