"""Accuracy and cost of the puck locator on the sim's robot images, against the true puck.

    MUJOCO_GL=egl python bench/bench_puck_locator.py [--random 50] [--seed 0] [--arm-cells 15]

Kinematic sim (arm parked clear, arm removal still in the loop): the puck put down by hand on
all 135 cell centres and at ``--random`` positions anywhere within +-15 mm of the centre of
random cells; each frame from ``observe()`` is located and compared with ``puck_position()``.
The same frames are also located without the bias correction (``refine_iterations=0``), to show
what it is worth. Then the arm sim: ``reset_puck(cell)`` leaves the arm in its retract pose
beside the puck, which is moved off-centre in that cell by hand. The cost of ``locate`` is timed
over the sweep's frames on one OpenCV thread (as the other benchmarks) and on OpenCV's default.
Writes the "Puck locator" section of docs/benchmarks.md. Run it alone: the machine has 2 cores.

    MUJOCO_GL=egl python bench/bench_puck_locator.py --accuracy [--positions 45] [--baseline REV]

Other pucks in other rooms: the world's puck 80-120 % of the nominal diameter and grey from
near-black to mid-grey, under each condition (lights at 60 % and 150 %, the speckled table,
noise, blur), the scene built directly (``PuckScene``) and the background retaken in that room;
the locator is told only the nominal puck. Each is compared with the locator at git revision
``REV`` (the one that assumed the nominal size and a dark puck). Writes docs/results/puck_locator.md.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from bench.report import machine, publish, write_section  # noqa: E402
from lfp_baxter.calibration.perception.puck_locator import PuckLocator  # noqa: E402
from lfp_baxter.drivers.mujoco_sim import MujocoSimDriver, SimConfig  # noqa: E402
from lfp_baxter.drivers.mujoco_sim.perturbations import scale_lights  # noqa: E402
from lfp_baxter.core.grid import GRID, Cell  # noqa: E402
from lfp_baxter.robots.description import DEFAULT_ROBOT, load_robot, robot_names  # noqa: E402

OFFSET_M = 0.015
ROOT = Path(__file__).resolve().parents[1]
BASELINE_REV = "40264f9"  # the locator before it measured the puck and compared colours


# -- scenes of other pucks and rooms, rendered directly ----------------------------------------
SIZES = (0.8, 0.9, 1.0, 1.1, 1.2)  # the world's puck diameter, as a share of the nominal 36 mm
SHADES = (0.02, 0.12, 0.25, 0.38, 0.5)  # grey of the puck's rgba (0.38: about the table's own brightness)
CONDITIONS = ("nominal", "light 60%", "light 150%", "table-texture", "noise", "blur")


def condition_effects(condition: str, seed: int = 0):
    """(scene edit, frame effect) of one condition; the perturbations' own for texture, noise, blur."""
    from lfp_baxter.drivers.mujoco_sim.perturbations import PERTURBATIONS

    if condition == "nominal":
        return None, None
    if condition.startswith("light "):
        return scale_lights(float(condition.split()[1].rstrip("%")) / 100.0), None
    p = PERTURBATIONS[condition]
    return p.spec, p.frame_effect(seed)


class PuckScene:
    """The sim's world with another puck (size, shade) in one condition, seen by the overhead
    camera without the robot (the parked arm is out of view; arm removal is tested apart), and
    the calibration with the background retaken in that room, as the robot would. The robot's
    side keeps the nominal workspace: ``locator`` is told only the nominal puck."""

    def __init__(self, calibration, workspace, size: float = 1.0, shade: float | None = None,
                 condition: str = "nominal", seed: int = 0) -> None:
        import dataclasses

        import mujoco

        from lfp_baxter.calibration.camera.table_view import undistort
        from lfp_baxter.drivers.mujoco_sim.camera import SimCamera, View
        from lfp_baxter.robots.scene import build_scene

        self._mujoco, self._undistort, self._view = mujoco, undistort, View.WITHOUT_ROBOT
        rgba = workspace.puck_rgba if shade is None else np.array([shade, shade, shade, 1.0])
        self.world = dataclasses.replace(workspace, puck_diameter=workspace.puck_diameter * size, puck_rgba=rgba)
        edit, effect = condition_effects(condition, seed)
        self.scene = build_scene(self.world, edit=edit)
        self.data = mujoco.MjData(self.scene.model)
        self.data.qpos[self.scene.arm_qpos_adr] = load_robot().clear_posture
        self.camera = SimCamera(self.scene, frame_effect=effect)
        self.info = calibration.info
        self.place([0.0, 3.0], z=-0.5)  # on the floor, out of view
        self.calibration = dataclasses.replace(calibration, background=self.camera.render(self.data, self._view))

    def place(self, xy, z: float | None = None) -> None:
        s, d = self.scene, self.data
        d.qpos[s.puck_qpos_adr : s.puck_qpos_adr + 3] = [xy[0], xy[1], self.world.table_top_z + self.world.puck_height / 2 if z is None else z]
        d.qpos[s.puck_qpos_adr + 3 : s.puck_qpos_adr + 7] = [1.0, 0.0, 0.0, 0.0]
        self._mujoco.mj_forward(s.model, d)

    def image(self, xy) -> np.ndarray:
        """The robot's image (undistorted, as ``observe()`` gives) with the puck's centre at ``xy``."""
        self.place(xy)
        return self._undistort(self.info, self.camera.render(self.data, self._view))


def _locate_all(driver, locators, positions, label):
    """For each xy: put the puck there, observe, locate with every locator. Returns per locator
    (errors mm, right cell, found) and the frames' first few images for timing."""
    ws = driver.workspace
    results = {name: {"errors": [], "right": 0, "found": 0} for name in locators}
    frames = []
    t0 = time.perf_counter()
    for n, xy in enumerate(positions, 1):
        driver.move_puck_by_hand(xy)
        image = driver.observe().image
        if len(frames) < 40 or n % 5 == 0:
            frames.append(image)
        truth = driver.puck_position()[:2]
        true_cell = ws.nearest_cell(truth)[0]
        for name, locator in locators.items():
            sighting = locator.locate(image)
            r = results[name]
            if sighting.found:
                r["found"] += 1
                r["errors"].append(float(np.linalg.norm(sighting.position_xy - truth) * 1000))
                r["right"] += sighting.cell == true_cell
            elif name == "locator":
                print(f"  not found at {np.round(xy, 4).tolist()}: {sighting.detail}", flush=True)
        if n % 25 == 0 or n == len(positions):
            e = results["locator"]["errors"]
            print(f"{label}: {n}/{len(positions)} placed, median {np.median(e):.2f} mm, worst {max(e):.2f} mm "
                  f"({time.perf_counter() - t0:.0f} s)", flush=True)
    return results, frames


def _time_locate(locator, frames, repeats: int) -> np.ndarray:
    for image in frames[:3]:
        locator.locate(image)
    times = []
    for _ in range(repeats):
        for image in frames:
            t0 = time.perf_counter()
            locator.locate(image)
            times.append((time.perf_counter() - t0) * 1000)
    return np.array(times)


def _row(label, r, total) -> str:
    e = np.array(r["errors"])
    return (f"| {label} | {total} | {r['found']} | {np.median(e):.2f} | {np.percentile(e, 95):.2f} | {e.max():.2f} | "
            f"{r['right']}/{total} |")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robot", default=DEFAULT_ROBOT, choices=robot_names(),
                        help="a robot of the catalogue (not with --accuracy: that table is Baxter's room)")
    parser.add_argument("--random", type=int, default=50, help="off-centre positions (random cells)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--arm-cells", type=int, default=15, help="cells placed beside the retracted arm")
    parser.add_argument("--repeats", type=int, default=5, help="timed passes over the kept frames")
    parser.add_argument("--accuracy", action="store_true", help="the table over puck sizes, shades and rooms")
    parser.add_argument("--positions", type=int, default=45, help="--accuracy: positions per scene")
    parser.add_argument("--baseline", default=BASELINE_REV, help="--accuracy: git revision to compare with")
    args = parser.parse_args()
    if args.accuracy:
        if args.robot != DEFAULT_ROBOT:
            parser.error("--accuracy measures Baxter's room; give no --robot with it")
        return accuracy(args)
    rng = np.random.default_rng(args.seed)
    cells = [Cell(x, y) for y in range(GRID.rows) for x in range(GRID.columns)]

    with MujocoSimDriver(SimConfig(motion="kinematic", robot=args.robot)) as sim:
        ws = sim.workspace
        locators = {"locator": PuckLocator(sim.calibration, ws),
                    "no bias correction": PuckLocator(sim.calibration, ws, refine_iterations=0)}
        centres = [ws.cell_centre_xy(c) for c in cells]
        random_cells = [cells[i] for i in rng.integers(0, len(cells), args.random)]
        off_centre = [ws.cell_centre_xy(c) + rng.uniform(-OFFSET_M, OFFSET_M, 2) for c in random_cells]
        print(f"kinematic sim: {len(centres)} cell centres, then {len(off_centre)} off-centre", flush=True)
        at_centres, frames = _locate_all(sim, locators, centres, "cell centres")
        at_random, more = _locate_all(sim, locators, off_centre, "off-centre")
        frames += more
        print(f"timing locate over {len(frames)} frames x {args.repeats}", flush=True)
        load = os.getloadavg()[0]
        default_threads = cv2.getNumThreads()
        cv2.setNumThreads(1)
        one_thread = _time_locate(locators["locator"], frames, args.repeats)
        cv2.setNumThreads(default_threads)
        threaded = _time_locate(locators["locator"], frames, args.repeats)
        cv2.setNumThreads(1)

    arm_rows = []
    with MujocoSimDriver(SimConfig(robot=args.robot)) as arm:
        locator = PuckLocator(arm.calibration, arm.workspace)
        spread = cells[:: max(1, len(cells) // args.arm_cells)][: args.arm_cells]
        print(f"arm sim: {len(spread)} cells beside the retracted arm", flush=True)
        for cell in spread:
            arm.reset_puck(cell)
            arm.move_puck_by_hand(arm.workspace.cell_centre_xy(cell) + rng.uniform(-OFFSET_M, OFFSET_M, 2))
            observation = arm.observe()
            truth = arm.puck_position()[:2]
            sighting = locator.locate(observation.image)
            mask = arm.perception.arm_mask(observation.joint_state)
            # how close the removed arm comes to the puck's edge, in pixels
            centre = locator._silhouette(truth)[2]
            free = cv2.distanceTransform((~mask).view(np.uint8), cv2.DIST_L2, 5)
            radius_px = float(np.sqrt(locator._silhouette(truth)[1] / np.pi))
            u, v = np.clip(np.round(centre).astype(int), 0, [mask.shape[1] - 1, mask.shape[0] - 1])
            gap = float(free[v, u]) - radius_px
            error = float(np.linalg.norm(sighting.position_xy - truth) * 1000) if sighting.found else float("nan")
            right = sighting.found and sighting.cell == arm.workspace.nearest_cell(truth)[0]
            arm_rows.append((cell, sighting.status, error, right, int(mask.sum()), gap))
            print(f"  {cell}: {sighting.status}, {error:.2f} mm, cell {'right' if right else 'WRONG'}, "
                  f"arm {int(mask.sum())} px, {gap:.0f} px from the puck's edge", flush=True)

    arm_errors = np.array([r[2] for r in arm_rows])
    robot_flag = "" if args.robot == DEFAULT_ROBOT else f" --robot {args.robot}"
    lines = [
        f"Written by `python bench/bench_puck_locator.py{robot_flag} --random {args.random} --seed {args.seed} "
        f"--arm-cells {args.arm_cells}` on {machine()}, {load_robot(args.robot).title}. `calibration/perception/puck_locator.py` on the frames of "
        "`observe()` (480 x 640, arm removal in the loop), against the sim's true puck "
        "(`puck_position()`); the puck put down by hand (`move_puck_by_hand`). Off-centre: uniform within "
        f"+-{OFFSET_M * 1000:.0f} mm of the centre of random cells, in x and y. Goals: median <= 2 mm, "
        "worst <= 4 mm, right cell 100 %, <= 5 ms per frame.",
        "",
        "| kinematic sim, arm parked clear | positions | found | median mm | p95 mm | worst mm | right cell |",
        "|---|---|---|---|---|---|---|",
        _row("cell centres", at_centres["locator"], len(centres)),
        _row("off-centre", at_random["locator"], len(off_centre)),
        _row("cell centres, no bias correction", at_centres["no bias correction"], len(centres)),
        _row("off-centre, no bias correction", at_random["no bias correction"], len(off_centre)),
        "",
        "Without the bias correction the silhouette's centroid (top face plus the cylinder's visible "
        "side) is taken for the top face's centre.",
        "",
        f"Beside the retracted arm (`SimConfig({'' if args.robot == DEFAULT_ROBOT else f'robot={args.robot!r}'})`, `reset_puck(cell)` then the puck moved off-centre by "
        f"hand), {len(arm_rows)} cells spread over the grid: "
        f"{sum(r[1] == 'found' for r in arm_rows)} found, {sum(r[3] for r in arm_rows)} in the right cell, "
        f"error median {np.nanmedian(arm_errors):.2f} mm, worst {np.nanmax(arm_errors):.2f} mm; the removed "
        f"arm covers {min(r[4] for r in arm_rows)}-{max(r[4] for r in arm_rows)} px of the frame and its mask "
        f"comes as close as {min(r[5] for r in arm_rows):.0f} px to the puck's rim (median "
        f"{np.median([r[5] for r in arm_rows]):.0f} px; below 0: the mask's margin touches the rim).",
        "",
        f"Cost of one `locate` (480 x 640), {len(one_thread)} calls over {len(frames)} frames, load average "
        f"{load:.1f} on the {os.cpu_count()} cores as timing began"
        + (" (other work shared the machine, which shows most in the p95):" if load > 1.5 else ":"),
        "",
        "| OpenCV threads | median ms | p95 ms |",
        "|---|---|---|",
        f"| 1 | {np.median(one_thread):.2f} | {np.percentile(one_thread, 95):.2f} |",
        f"| {default_threads} (default) | {np.median(threaded):.2f} | {np.percentile(threaded, 95):.2f} |",
    ]
    body = "\n".join(lines)
    write_section("Puck locator" if args.robot == DEFAULT_ROBOT else f"Puck locator: {args.robot}", body)
    print(body)
    return 0


def baseline_locator_class(rev: str):
    """``PuckLocator`` as it was at git revision ``rev``, loaded beside today's."""
    import importlib.util
    import subprocess

    source = subprocess.run(["git", "show", f"{rev}:calibration/perception/puck_locator.py"], cwd=ROOT, check=True,
                            capture_output=True, text=True).stdout
    name = f"puck_locator_{rev}"
    module = importlib.util.module_from_spec(importlib.util.spec_from_loader(name, loader=None))
    sys.modules[name] = module  # dataclasses look their module up
    exec(compile(source, f"{rev}:calibration/perception/puck_locator.py", "exec"), module.__dict__)
    return module.PuckLocator


def spread_positions(workspace, count: int, rng) -> list[np.ndarray]:
    """``count`` cells spread evenly over the grid (the corners among them), each with the puck
    put down uniformly within +-OFFSET_M of the cell's centre."""
    cells = [Cell(x, y) for y in range(GRID.rows) for x in range(GRID.columns)]
    picked = [cells[i] for i in np.unique(np.linspace(0, len(cells) - 1, count).round().astype(int))]
    return [workspace.cell_centre_xy(c) + rng.uniform(-OFFSET_M, OFFSET_M, 2) for c in picked]


def sweep(scene: PuckScene, locators: dict, positions, workspace) -> dict:
    """Per locator: errors (mm) of the found, right cells, IoUs and measured diameters, misses."""
    out = {name: {"errors": [], "right": 0, "iou": [], "diameter": [], "missed": []} for name in locators}
    built = {name: make(scene.calibration, workspace) for name, make in locators.items()}
    for xy in positions:
        image = scene.image(xy)
        cell = workspace.nearest_cell(xy)[0]
        for name, locator in built.items():
            sighting, r = locator.locate(image), out[name]
            if sighting.found:
                r["errors"].append(float(np.linalg.norm(sighting.position_xy - xy) * 1000))
                r["right"] += sighting.cell == cell
                r["iou"].append(sighting.confidence)
                r["diameter"].append(getattr(sighting, "diameter_m", None) or np.nan)
            else:
                r["missed"].append(sighting.detail)
    return out


def _cells(r, total) -> str:
    e = np.array(r["errors"])
    if not len(e):
        return f"0/{total} | - | - | 0/{total}"
    return f"{len(e)}/{total} | {np.median(e):.2f} | {e.max():.2f} | {r['right']}/{total}"


def accuracy(args) -> int:
    rng = np.random.default_rng(args.seed)
    with MujocoSimDriver(SimConfig(motion="kinematic")) as sim:
        calibration, ws = sim.calibration, sim.workspace
    positions = spread_positions(ws, args.positions, rng)
    locators = {"new": PuckLocator, "old": baseline_locator_class(args.baseline)}
    scenes = [("nominal", size, shade) for size in SIZES for shade in SHADES]
    scenes += [(c, size, shade) for c in CONDITIONS[1:] for size in (0.8, 1.0, 1.2) for shade in (0.02, 0.38, 0.5)]
    rows, all_new, t0 = [], [], time.perf_counter()
    for condition, size, shade in scenes:
        scene = PuckScene(calibration, ws, size, shade, condition, seed=args.seed)
        result = sweep(scene, locators, positions, ws)
        new, old = result["new"], result["old"]
        all_new.append(new)
        iou, diameter = np.array(new["iou"] or [np.nan]), np.array(new["diameter"] or [np.nan]) * 1000
        rows.append(f"| {condition} | {size:.1f} | {shade:.2f} | {_cells(new, len(positions))} | "
                    f"{np.nanmin(iou):.2f} | {np.nanmedian(diameter):.1f} ({size * ws.puck_diameter * 1000:.1f}) | "
                    f"{_cells(old, len(positions))} |")
        print(rows[-1], f"({time.perf_counter() - t0:.0f} s)", flush=True)
        for detail in new["missed"][:3]:
            print("   new missed:", detail, flush=True)
    errors = np.concatenate([r["errors"] for r in all_new])
    total = len(scenes) * len(positions)
    found = sum(len(r["errors"]) for r in all_new)
    right = sum(r["right"] for r in all_new)
    lines = [
        "# Puck locator: other pucks, other rooms",
        "",
        f"Written by `MUJOCO_GL=egl python bench/bench_puck_locator.py --accuracy --positions {args.positions} "
        f"--seed {args.seed} --baseline {args.baseline}` on {machine()}.",
        "",
        "The world's puck is changed (diameter as a share of the nominal 36 mm, grey rgba shade; 0.02 is "
        "the nominal near-black) and the room with it (lights scaled, the `table-texture`, `noise` and "
        "`blur` perturbations of `drivers/mujoco_sim/perturbations.py`); the background is retaken in "
        "that room, as the robot does, and the locator is told only the nominal puck. Each scene: "
        f"{len(positions)} cells spread evenly over the grid (corners included), the puck put down "
        f"uniformly within +-{OFFSET_M * 1000:.0f} mm of each centre; the robot's image rendered without "
        "the robot (arm parked clear; arm removal is measured in docs/benchmarks.md). Error: the found "
        "top-face centre against the true one. *new*: `calibration/perception/puck_locator.py`; *old*: the locator at "
        f"`{args.baseline}`, which compared every blob with the nominal puck and looked only for dark ones. "
        "Goals: median <= 2 mm, worst <= 4 mm, 100 % right cell.",
        "",
        f"All scenes, new: {found}/{total} found, {right}/{total} in the right cell, error median "
        f"{np.median(errors):.2f} mm, worst {errors.max():.2f} mm.",
        "",
        "| condition | size | shade | new found | median mm | worst mm | right cell | least IoU | measured diameter mm (true) "
        "| old found | median mm | worst mm | right cell |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
        *rows,
    ]
    publish("\n".join(lines) + "\n", ROOT / "docs" / "results" / "puck_locator.md")
    return 0


if __name__ == "__main__":
    sys.exit(main())
