"""The grid detector under changed rooms: does the camera's pose come out of the empty grid's image?

    MUJOCO_GL=egl python bench/bench_grid_detection.py [--before FILE] [--cache DIR]

Each condition renders the sim's empty scene once (antialiased, as calibration renders it),
calibrates the camera's pose from it (``lfp_baxter.calibration.camera.pose_estimation.calibrate_pose``, the nominal
intrinsics) and compares the pose with the sim's true camera. ``--before FILE``: another
``grid_detection.py`` (e.g. an older one, ``git show REV:calibration/camera/grid_detection.py``),
measured on the same images beside the current one. Conditions marked "refuse" show no whole
grid and must end in GridNotFoundError. Prints a markdown table (docs/results/grid_detection.md);
run it alone, it renders about 35 scenes (under a minute on one core).
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import os
import re
import sys
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import cv2  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from lfp_baxter.calibration.camera import pose_estimation  # noqa: E402
from lfp_baxter.calibration.camera.camera_pose import workspace_camera  # noqa: E402
from lfp_baxter.drivers.mujoco_sim.perturbations import PERTURBATIONS  # noqa: E402
from lfp_baxter.drivers.mujoco_sim.scene_edits import scale_lights, speckle  # noqa: E402
from lfp_baxter.drivers.mujoco_sim.camera import render_empty_table  # noqa: E402
from lfp_baxter.robots.workspace import load_workspace  # noqa: E402

NOMINAL = load_workspace()


def _table(rgb):
    return lambda ws: dataclasses.replace(ws, table_rgba=np.array([*rgb, 1.0]))


def _grain(streaks: int, brightness: float, seed: int = 1):
    """A table with thin lighter streaks, as a wood grain: long thin bright bands along the image's
    columns, parallel to the grid's column lines, some of them inside the grid."""
    def edit(spec, ws):
        rng = np.random.default_rng(seed)
        size = 256
        texels = np.tile(np.asarray(ws.table_rgba[:3]) * 255, (size, size, 1))
        for row in rng.choice(size, streaks, replace=False):
            texels[row] = np.clip(texels[row] * rng.uniform(1.2, brightness), 0, 255)
        texture = spec.add_texture(name="grain", type=mujoco.mjtTexture.mjTEXTURE_2D, width=size, height=size,
                                   nchannel=3)
        texture.data = texels.astype(np.uint8).tobytes()
        material = spec.add_material(name="grain", texrepeat=[3, 3], texuniform=True)
        material.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "grain"
        spec.geom("table").material = "grain"
        spec.geom("table").rgba = [1, 1, 1, 1]
    return edit


def _tape(offset_cells: float, width_m: float = 0.008, length_cells: float = 17):
    """A strip of white tape along the grid's rows, ``offset_cells`` above the grid's bottom line."""
    def edit(spec, ws):
        position = ws.grid_centre_xy + (offset_cells - ws.grid.rows / 2) * ws.cell_size * ws.row_axis
        spec.worldbody.add_geom(name="tape", type=mujoco.mjtGeom.mjGEOM_BOX,
                                size=[width_m / 2, length_cells * ws.cell_size / 2, 0.0005],
                                pos=[*position, ws.table_top_z + 0.0006], rgba=[0.95, 0.95, 0.95, 1.0],
                                contype=0, conaffinity=0, group=0)
    return edit


def _sheet(rgb, fraction: float = 1.0):
    """A thin sheet lying on the grid, over its left ``fraction`` (the image's left: base +y)."""
    def edit(spec, ws):
        width, depth = ws.grid.columns * ws.cell_size + 0.04, ws.grid.rows * ws.cell_size + 0.04
        x, y = ws.grid_centre_xy
        spec.worldbody.add_geom(name="sheet", type=mujoco.mjtGeom.mjGEOM_BOX,
                                size=[depth / 2, width * fraction / 2, 0.001],
                                pos=[x, y + width * (1 - fraction) / 2, ws.table_top_z + 0.002],
                                rgba=[*rgb, 1.0], contype=0, conaffinity=0, group=0)
    return edit


def _both(*edits):
    def edit(spec, ws):
        for e in edits:
            e(spec, ws)
    return edit


def _noise(sigma: float):
    def effect(image, rng):
        noisy = image.astype(np.float32) + rng.normal(0.0, sigma, image.shape).astype(np.float32)
        return np.clip(np.rint(noisy), 0, 255).astype(np.uint8)
    return effect


def _blur(sigma: float):
    return lambda image, rng: cv2.GaussianBlur(image, (0, 0), sigma)


def _jpeg(quality: int):
    def effect(image, rng):
        _, data = cv2.imencode(".jpg", image[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, quality])
        return cv2.imdecode(data, cv2.IMREAD_COLOR)[..., ::-1].copy()
    return effect


def _camera_away(metres: float):
    """The camera moved towards the robot: the grid's near rows, then only the table's edge and the floor."""
    return lambda ws: dataclasses.replace(
        ws, camera=dataclasses.replace(ws.camera, position=ws.camera.position + [-metres, 0, 0]))


@dataclasses.dataclass(frozen=True)
class Condition:
    name: str
    world: object = None  # Workspace -> Workspace
    spec: object = None  # (MjSpec, Workspace) -> None
    frame: object = None  # (image, rng) -> image
    grid: bool = True  # False: the grid cannot be found, and must be refused


CONDITIONS = [
    Condition("nominal"),
    *(Condition(f"light x{f:g}", spec=scale_lights(f)) for f in (0.4, 0.6, 1.35, 2.0)),
    Condition("light-side", spec=PERTURBATIONS["light-side"].spec),
    Condition("second-light", spec=PERTURBATIONS["second-light"].spec),
    Condition("table-colour", world=PERTURBATIONS["table-colour"].world),
    Condition("table light grey 0.7", world=_table((0.7, 0.7, 0.7))),
    Condition("table dark green", world=_table((0.10, 0.30, 0.12))),
    Condition("table-texture", spec=PERTURBATIONS["table-texture"].spec),
    Condition("speckle 35% at 0.35", spec=speckle(0.35, 0.35)),
    Condition("distractor", spec=PERTURBATIONS["distractor"].spec),
    Condition("noise sigma 8", frame=_noise(8)),
    Condition("noise sigma 16", frame=_noise(16)),
    *(Condition(f"blur sigma {s:g} px", frame=_blur(s)) for s in (1, 2, 3)),
    # combinations nobody asked for: the detector should not need each change alone
    Condition("light x1.35 + noise 8 + blur 1.5", spec=scale_lights(1.35),
              frame=lambda image, rng: _noise(8)(_blur(1.5)(image, rng), rng)),
    Condition("JPEG quality 30", frame=_jpeg(30)),
    Condition("light x0.4 + noise 16", spec=scale_lights(0.4), frame=_noise(16)),
    Condition("grey table + light x1.15", world=_table((0.7, 0.7, 0.7)), spec=scale_lights(1.15)),
    Condition("side light + blur 2", spec=PERTURBATIONS["light-side"].spec, frame=_blur(2)),
    Condition("camera-moved", world=PERTURBATIONS["camera-moved"].world),
    Condition("light speckle (flecks 1.5x)", spec=speckle(0.35, 1.5)),
    Condition("wood grain along the columns", spec=_grain(40, 1.8)),
    Condition("white tape beside the grid", spec=_tape(-1.5)),
    Condition("white tape across a row of cells", spec=_tape(4.5)),
    Condition("grey sheet over the left third", spec=_sheet((0.5, 0.5, 0.5), 1 / 3), grid=False),
    Condition("white sheet over the grid", spec=_sheet((0.95, 0.95, 0.95)), grid=False),
    Condition("black image", frame=lambda image, rng: np.zeros_like(image), grid=False),
    Condition("grey table overexposed (light x1.35)", world=_table((0.7, 0.7, 0.7)), spec=scale_lights(1.35),
              grid=False),
    Condition("grid partly out of view", world=_camera_away(0.45), grid=False),
    Condition("camera away from the grid", world=_camera_away(0.6), grid=False),
]


def render(condition: Condition, seed: int = 0) -> tuple[np.ndarray, object]:
    """The empty scene's antialiased image under ``condition``, and the world it was built from."""
    world = condition.world(NOMINAL) if condition.world else NOMINAL
    image = render_empty_table(world, condition.spec)
    if condition.frame is not None:
        image = condition.frame(image, np.random.default_rng(seed))
    return image, world


def measure(image: np.ndarray, world) -> dict:
    """Calibrate from ``image`` with the nominal intrinsics; the pose against the world's camera."""
    info, true_pose = workspace_camera(world.camera)
    try:
        fit = pose_estimation.calibrate_pose(image, info, NOMINAL)
    except ValueError as exc:
        return {"found": False, "error": str(exc)}
    return {"found": True, "position_mm": 1000 * float(np.linalg.norm(fit.pose.position - true_pose.position)),
            "rms_px": fit.reprojection_rms_px}


def _load_detector(path: str):
    spec = importlib.util.spec_from_file_location("other_grid_detection", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look their module up
    spec.loader.exec_module(module)
    return module.detect_grid_intersections


def _cell(result: dict) -> str:
    if result["found"]:
        return f"yes | {result['position_mm']:.2f} | {result['rms_px']:.3f}"
    found = re.match(r"found (\d+) horizontal and (\d+) vertical", result["error"])
    return (f"no ({found[1]} + {found[2]} lines) | |" if found else f"no ({result['error']}) | |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--before", help="another grid_detection.py, measured beside calibration/camera/grid_detection.py")
    parser.add_argument("--cache", type=Path, help="keep the rendered images in this folder (re-runs skip rendering)")
    args = parser.parse_args()
    detectors = {"this": pose_estimation.detect_grid_intersections}
    if args.before:
        detectors = {"before": _load_detector(args.before), "after": detectors["this"]}
    head = " | ".join(f"{name}: found | position error (mm) | RMS (px)" for name in detectors)
    print(f"| condition | must | {head} |")
    print("|---|---|" + "---|---:|---:|" * len(detectors))
    refusals = []
    for condition in CONDITIONS:
        cached = args.cache / f"{re.sub(r'[^A-Za-z0-9.+-]', '_', condition.name)}.npy" if args.cache else None
        if cached is not None and cached.exists():
            image = np.load(cached)
            world = condition.world(NOMINAL) if condition.world else NOMINAL
        else:
            image, world = render(condition)
            if cached is not None:
                cached.parent.mkdir(parents=True, exist_ok=True)
                np.save(cached, image)
        cells = []
        for name, detector in detectors.items():
            pose_estimation.detect_grid_intersections = detector
            result = measure(image, world)
            cells.append(_cell(result))
            if not result["found"] and name != "before":
                refusals.append(f"- {condition.name}: {result['error']}")
        print(f"| {condition.name} | {'calibrate' if condition.grid else 'refuse'} | {' | '.join(cells)} |")
    print("\nWhat the detector says where it finds no grid:\n")
    print("\n".join(refusals))


if __name__ == "__main__":
    main()
