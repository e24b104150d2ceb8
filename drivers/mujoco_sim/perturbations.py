"""Named changes of the simulated world, one at a time: the robustness suite's scenes.

A :class:`Perturbation` changes the sim's *world* only: the scene MuJoCo builds (lights, the
table's colour or texture, the puck's shade and size, a distractor, the camera's pose, the
human's sleeve) and the frames its camera gives (noise, blur). The robot's side is never told:
the driver keeps the nominal workspace for everything a real robot would know (the puck's
nominal size for the locator, the planner's geometry, the nominal intrinsics) and calibrates
its camera, and takes the background for arm removal, from the perturbed camera's own image,
as a real robot calibrates in its room. Chosen with the driver spec ``sim+perturb=NAME``.

Where a perturbation needs more than the changed world, it says so:
``recalibrate`` (camera-moved: run ``lfp calibrate`` through the perturbed driver and evaluate
with that calibration), ``demonstrations`` (sleeve-colour: the sleeve is only ever seen in the
human's demonstrations, so they are recorded again and the experts retrained on them), and
``avoid_cells`` (cells the object stands on: evaluations leave out the starts whose expert path
crosses them).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass

import cv2
import mujoco
import numpy as np

from lfp.grid import Cell
from robots.scene import HUMAN_BODY
from robots.workspace import CameraConfig, Workspace

WorldEdit = Callable[[Workspace], Workspace]
SpecEdit = Callable[[mujoco.MjSpec, Workspace], None]
FrameEffect = Callable[[np.ndarray, np.random.Generator], np.ndarray]

# The distractor: a blue block on pushpull's middle row, which pushpull never uses; movetopos
# leaves out the 8 starts whose path runs along that row through it (see docs/results/robustness.md).
DISTRACTOR_CELL = Cell(7, 4)
DISTRACTOR_SIZE_M = 0.03
DISTRACTOR_RGBA = (0.15, 0.30, 0.75, 1.0)
# camera-moved: 2.9 cm and 3.0 degrees, about a tilted axis (neither along the image's axes).
CAMERA_SHIFT_M = np.array([0.02, -0.015, 0.015])
CAMERA_TILT_DEG = 3.0
CAMERA_TILT_AXIS = np.array([0.6, 0.8, 0.0])
NOISE_SIGMA = 8.0  # grey levels of 255
BLUR_SIGMA_PX = 1.5
SLEEVE_RGBA = (0.15, 0.25, 0.55, 1.0)  # a blue sleeve on the upper arm and forearm; the hand stays bare


@dataclass(frozen=True)
class Perturbation:
    name: str
    description: str
    world: WorldEdit | None = None  # the world's workspace geometry and colours
    spec: SpecEdit | None = None  # further edits of the scene before it is compiled
    frame: FrameEffect | None = None  # applied to every frame the camera renders
    avoid_cells: tuple[Cell, ...] = ()  # cells an object stands on
    recalibrate: bool = False  # evaluate with `lfp calibrate` run through the perturbed driver
    demonstrations: bool = False  # only the human's demonstrations show it: record them again

    def world_workspace(self, nominal: Workspace) -> Workspace:
        """The workspace the sim builds its world from (the robot keeps ``nominal``)."""
        return self.world(nominal) if self.world is not None else nominal

    def frame_effect(self, seed: int = 0) -> Callable[[np.ndarray], np.ndarray] | None:
        """The camera's frame effect with its own random stream (reproducible per driver)."""
        if self.frame is None:
            return None
        rng = np.random.default_rng(seed)
        return lambda image: self.frame(image, rng)

    def summary(self) -> dict:
        """Plain data for the learning side (which never imports this module)."""
        return {"name": self.name, "description": self.description,
                "avoid_cells": [[c.x, c.y] for c in self.avoid_cells],
                "recalibrate": self.recalibrate, "demonstrations": self.demonstrations}


# -- lights ------------------------------------------------------------------------------------
def _scale_lights(factor: float) -> SpecEdit:
    def edit(spec: mujoco.MjSpec, ws: Workspace) -> None:
        head = spec.visual.headlight
        head.ambient = list(np.asarray(head.ambient) * factor)
        head.diffuse = list(np.asarray(head.diffuse) * factor)
        for light in spec.lights:
            light.diffuse = list(np.asarray(light.diffuse) * factor)
    return edit


def _aimed(position, target) -> list[float]:
    direction = np.asarray(target, dtype=float) - np.asarray(position, dtype=float)
    return list(direction / np.linalg.norm(direction))


def _light_from_side(spec: mujoco.MjSpec, ws: Workspace) -> None:
    # The room's main light moved from overhead to the robot's left, 40 degrees above the table.
    target = [*ws.grid_centre_xy, ws.table_top_z]
    position = [ws.grid_centre_xy[0], ws.grid_centre_xy[1] + 1.5, ws.table_top_z + 1.26]
    for light in spec.lights:
        light.pos = position
        light.dir = _aimed(position, target)


def _second_light(spec: mujoco.MjSpec, ws: Workspace) -> None:
    # A lamp at the far right corner of the table, 1.2 m up, aimed at the grid.
    target = [*ws.grid_centre_xy, ws.table_top_z]
    position = [ws.grid_centre_xy[0] + 0.7, ws.grid_centre_xy[1] - 0.8, ws.table_top_z + 1.2]
    spec.worldbody.add_light(name="second", pos=position, dir=_aimed(position, target),
                             diffuse=[0.3, 0.3, 0.3], specular=[0, 0, 0], castshadow=False, cutoff=60)


# -- table, puck, distractor, human ------------------------------------------------------------
def _table_texture(spec: mujoco.MjSpec, ws: Workspace) -> None:
    # A speckled surface (as a laminate or worn wood): the table's colour with darker flecks.
    base = np.asarray(ws.table_rgba[:3])
    spec.add_texture(name="table_speckle", type=mujoco.mjtTexture.mjTEXTURE_2D,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_FLAT, mark=mujoco.mjtMark.mjMARK_RANDOM,
                     random=0.12, rgb1=list(base), rgb2=list(base), markrgb=list(base * 0.6),
                     width=512, height=512)
    material = spec.add_material(name="table_speckle", texrepeat=[3, 3], texuniform=True)
    material.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "table_speckle"
    table = spec.geom("table")
    table.material = "table_speckle"
    table.rgba = [1, 1, 1, 1]


def _distractor(spec: mujoco.MjSpec, ws: Workspace) -> None:
    # Visual only (no contact): what is tested is seeing it, not the arm's clearance around it.
    x, y = ws.cell_centre_xy(DISTRACTOR_CELL)
    half = DISTRACTOR_SIZE_M / 2
    spec.worldbody.add_geom(name="distractor", type=mujoco.mjtGeom.mjGEOM_BOX, size=[half, half, half],
                            pos=[x, y, ws.table_top_z + half], rgba=list(DISTRACTOR_RGBA),
                            contype=0, conaffinity=0, group=0)


def _sleeve(spec: mujoco.MjSpec, ws: Workspace) -> None:
    for segment in ("upper_arm", "forearm"):
        for geom in spec.body(HUMAN_BODY.format(segment)).geoms:
            geom.rgba = list(SLEEVE_RGBA)


def _world(**changes) -> WorldEdit:
    return lambda ws: dataclasses.replace(ws, **{k: (v(ws) if callable(v) else v) for k, v in changes.items()})


def _rotation(axis: np.ndarray, degrees: float) -> np.ndarray:
    axis = axis / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    angle = np.radians(degrees)
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


def moved_camera(camera: CameraConfig) -> CameraConfig:
    """The camera shifted by ``CAMERA_SHIFT_M`` and turned by ``CAMERA_TILT_DEG``."""
    rotation = _rotation(CAMERA_TILT_AXIS, CAMERA_TILT_DEG)
    xyaxes = np.concatenate([rotation @ camera.xyaxes[:3], rotation @ camera.xyaxes[3:]])
    return dataclasses.replace(camera, position=camera.position + CAMERA_SHIFT_M, xyaxes=xyaxes)


# -- frames ------------------------------------------------------------------------------------
def _noise(image: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    noisy = image.astype(np.float32) + rng.normal(0.0, NOISE_SIGMA, image.shape).astype(np.float32)
    return np.clip(np.rint(noisy), 0, 255).astype(np.uint8)


def _blur(image: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    return cv2.GaussianBlur(image, (0, 0), BLUR_SIGMA_PX)


PERTURBATIONS: dict[str, Perturbation] = {p.name: p for p in (
    Perturbation("light-dim", "every light at 60% (headlight and the overhead light)", spec=_scale_lights(0.6)),
    Perturbation("light-bright", "every light at 135%", spec=_scale_lights(1.35)),
    Perturbation("light-side", "the overhead light moved to the robot's left, 40 degrees above the table",
                 spec=_light_from_side),
    Perturbation("second-light", "a second lamp (30% diffuse) at the table's far right corner, 1.2 m up",
                 spec=_second_light),
    Perturbation("table-colour", "the table blue-grey (0.42, 0.45, 0.52) instead of brown (0.45, 0.38, 0.30)",
                 world=_world(table_rgba=np.array([0.42, 0.45, 0.52, 1.0]))),
    Perturbation("table-texture", "the table speckled: its brown with darker flecks (12% of texels)",
                 spec=_table_texture),
    Perturbation("puck-shade", "the puck dark grey (0.12) instead of near-black (0.02)",
                 world=_world(puck_rgba=np.array([0.12, 0.12, 0.12, 1.0]))),
    Perturbation("puck-small", "the puck's diameter 10% smaller (32.4 mm); the robot assumes 36 mm",
                 world=_world(puck_diameter=lambda ws: ws.puck_diameter * 0.9)),
    Perturbation("puck-large", "the puck's diameter 10% larger (39.6 mm); the robot assumes 36 mm",
                 world=_world(puck_diameter=lambda ws: ws.puck_diameter * 1.1)),
    Perturbation("distractor", f"a blue 3 cm block standing on cell ({DISTRACTOR_CELL.x}, {DISTRACTOR_CELL.y})",
                 spec=_distractor, avoid_cells=(DISTRACTOR_CELL,)),
    Perturbation("noise", f"Gaussian noise on every camera frame, sigma {NOISE_SIGMA:g} grey levels",
                 frame=_noise),
    Perturbation("blur", f"Gaussian blur on every camera frame, sigma {BLUR_SIGMA_PX:g} px", frame=_blur),
    Perturbation("sleeve-colour", "the human demonstrator wears a blue sleeve (upper arm and forearm)",
                 spec=_sleeve, demonstrations=True),
    Perturbation("camera-moved", f"the camera moved {np.linalg.norm(CAMERA_SHIFT_M) * 100:.1f} cm and turned "
                 f"{CAMERA_TILT_DEG:g} degrees, then recalibrated from its image (lfp calibrate)",
                 world=_world(camera=lambda ws: moved_camera(ws.camera)), recalibrate=True),
)}


def get_perturbation(name: str) -> Perturbation:
    """The perturbation called ``name``; a ValueError naming the known ones otherwise."""
    try:
        return PERTURBATIONS[name]
    except KeyError:
        raise ValueError(f"unknown perturbation {name!r}; known: {', '.join(PERTURBATIONS)}") from None
