"""How a perturbation changes the simulated world: edits of the workspace the scene is built
from (``WorldEdit``), of the scene's ``MjSpec`` before it compiles (``SpecEdit``), and of every
frame the camera renders (``FrameEffect``), each made from its parameters; and a sequence of
edits as one. The catalogue that names them and their values is ``perturbations``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import cv2
import mujoco
import numpy as np

from lfp_baxter.core.grid import Cell
from lfp_baxter.robots.scene import GROUP_WORLD, HUMAN_BODY
from lfp_baxter.robots.workspace import CameraConfig, Workspace

__all__ = ["DROPPED_OBJECT", "FLECK_SHADE", "LIGHT_DISTANCE_M", "FrameEffect", "SpecEdit", "WorldEdit", "blur", "block",
           "compose_frame", "compose_spec", "compose_world", "dropped_object", "dropped_object_xy", "jpeg", "lamp",
           "light_from", "light_from_side", "noise", "rotation", "scale_lights", "second_light", "shifted_camera",
           "sleeve", "speckle", "turned_camera", "workspace_with"]

WorldEdit = Callable[[Workspace], Workspace]
SpecEdit = Callable[[mujoco.MjSpec, Workspace], None]
FrameEffect = Callable[[np.ndarray, np.random.Generator], np.ndarray]

# The metre lengths below are for the reference 4 cm cell: each is used times the table's
# ``Workspace.scale``, so an edit looks the same on every table.
LIGHT_DISTANCE_M = 1.96  # a moved light or a lamp: this far from the grid's centre (light-side's distance)
FLECK_SHADE = 0.6  # a speckled table's flecks: the table's colour times this
# object-drop's object: a red block (not the puck's dark disc), on the table beside the grid's
# column 0 (the robot's left), where no cell's path goes; hidden (alpha 0) until it is put down.
DROPPED_OBJECT = "dropped_object"
DROPPED_OBJECT_HALF_M = (0.03, 0.02, 0.0175)  # 6 x 4 cm, 3.5 cm tall
DROPPED_OBJECT_RGBA = (0.80, 0.20, 0.12, 1.0)
DROPPED_OBJECT_GAP_M = 0.06  # from the grid's edge to the block's centre


# -- lights ------------------------------------------------------------------------------------
def scale_lights(factor) -> SpecEdit:
    """Every light's diffuse (and the headlight's ambient) times ``factor``: a number or per channel."""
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


def light_from_side(spec: mujoco.MjSpec, ws: Workspace) -> None:
    """The room's main light moved from overhead to the robot's left, 40 degrees above the table."""
    target = [*ws.grid_centre_xy, ws.table_top_z]
    position = [ws.grid_centre_xy[0], ws.grid_centre_xy[1] + 1.5 * ws.scale, ws.table_top_z + 1.26 * ws.scale]
    for light in spec.lights:
        light.pos = position
        light.dir = _aimed(position, target)


def second_light(spec: mujoco.MjSpec, ws: Workspace) -> None:
    """A lamp at the far right corner of the table, 1.2 m up (on the reference table), aimed at the grid."""
    target = [*ws.grid_centre_xy, ws.table_top_z]
    position = [ws.grid_centre_xy[0] + 0.7 * ws.scale, ws.grid_centre_xy[1] - 0.8 * ws.scale,
                ws.table_top_z + 1.2 * ws.scale]
    spec.worldbody.add_light(name="second", pos=position, dir=_aimed(position, target),
                             diffuse=[0.3, 0.3, 0.3], specular=[0, 0, 0], castshadow=False, cutoff=60)


def _light_position(ws: Workspace, azimuth_deg: float, elevation_deg: float) -> tuple[list, list]:
    az, el = np.radians(azimuth_deg), np.radians(elevation_deg)
    target = np.array([*ws.grid_centre_xy, ws.table_top_z])
    position = target + LIGHT_DISTANCE_M * ws.scale * np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    return list(position), _aimed(position, target)


def light_from(azimuth_deg: float, elevation_deg: float) -> SpecEdit:
    """The overhead light moved to come from that direction (azimuth from the robot's forward +x
    towards its left +y; elevation above the table)."""
    def edit(spec: mujoco.MjSpec, ws: Workspace) -> None:
        spec.light("top").pos, spec.light("top").dir = _light_position(ws, azimuth_deg, elevation_deg)
    return edit


def lamp(azimuth_deg: float, elevation_deg: float, diffuse: float) -> SpecEdit:
    """One more lamp from that direction, aimed at the grid."""
    def edit(spec: mujoco.MjSpec, ws: Workspace) -> None:
        position, direction = _light_position(ws, azimuth_deg, elevation_deg)
        spec.worldbody.add_light(name=f"lamp{len(spec.lights)}", pos=position, dir=direction,
                                 diffuse=[diffuse] * 3, specular=[0, 0, 0], castshadow=False, cutoff=60)
    return edit


# -- table, objects, human ---------------------------------------------------------------------
def speckle(density: float, shade: float = FLECK_SHADE) -> SpecEdit:
    """A speckled surface (as a laminate or worn wood): the table's colour with flecks of
    ``shade`` times it (darker below 1) on a share ``density`` of the texels."""
    def edit(spec: mujoco.MjSpec, ws: Workspace) -> None:
        base = np.asarray(ws.table_rgba[:3])
        spec.add_texture(name="table_speckle", type=mujoco.mjtTexture.mjTEXTURE_2D,
                         builtin=mujoco.mjtBuiltin.mjBUILTIN_FLAT, mark=mujoco.mjtMark.mjMARK_RANDOM,
                         random=density, rgb1=list(base), rgb2=list(base), markrgb=list(base * shade),
                         width=512, height=512)
        material = spec.add_material(name="table_speckle", texrepeat=[3, 3], texuniform=True)
        material.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "table_speckle"
        table = spec.geom("table")
        table.material = "table_speckle"
        table.rgba = [1, 1, 1, 1]
    return edit


def block(name: str, cell: Cell, size_m: float, rgba) -> SpecEdit:
    """A cube of side ``size_m`` (on the reference table) standing on ``cell``. Visual only (no contact): what is tested
    is seeing it, not the arm's clearance around it."""
    def edit(spec: mujoco.MjSpec, ws: Workspace) -> None:
        x, y = ws.cell_centre_xy(cell)
        half = size_m * ws.scale / 2
        spec.worldbody.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_BOX, size=[half, half, half],
                                pos=[x, y, ws.table_top_z + half], rgba=list(rgba), contype=0, conaffinity=0, group=0)
    return edit


def dropped_object_xy(ws: Workspace) -> np.ndarray:
    """Where object-drop puts its block: beside the grid's column 0, level with the grid's centre."""
    beside = ws.grid.columns * ws.cell_size / 2.0 + DROPPED_OBJECT_GAP_M * ws.scale
    return ws.grid_centre_xy - beside * ws.column_axis


def dropped_object(spec: mujoco.MjSpec, ws: Workspace) -> None:
    """object-drop's block, in place but hidden (MuJoCo draws no alpha-0 geom: no cost) until
    ``changing_world`` shows it. Visual only (no contact), as the distractor."""
    half = [h * ws.scale for h in DROPPED_OBJECT_HALF_M]
    spec.worldbody.add_geom(name=DROPPED_OBJECT, type=mujoco.mjtGeom.mjGEOM_BOX, size=list(half),
                            pos=[*dropped_object_xy(ws), ws.table_top_z + half[2]],
                            rgba=[*DROPPED_OBJECT_RGBA[:3], 0.0], contype=0, conaffinity=0, group=GROUP_WORLD)


def sleeve(rgba) -> SpecEdit:
    """The human's upper arm and forearm in ``rgba`` (the hand stays bare)."""
    def edit(spec: mujoco.MjSpec, ws: Workspace) -> None:
        for segment in ("upper_arm", "forearm"):
            for geom in spec.body(HUMAN_BODY.format(segment)).geoms:
                geom.rgba = list(rgba)
    return edit


def workspace_with(**changes) -> WorldEdit:
    """The workspace with fields replaced; a callable value is called with the workspace."""
    return lambda ws: dataclasses.replace(ws, **{k: (v(ws) if callable(v) else v) for k, v in changes.items()})


# -- the camera --------------------------------------------------------------------------------
def rotation(axis: np.ndarray, degrees: float) -> np.ndarray:
    """The rotation by ``degrees`` about ``axis`` (Rodrigues)."""
    axis = axis / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    angle = np.radians(degrees)
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


def turned_camera(camera: CameraConfig, axis: np.ndarray, degrees: float) -> CameraConfig:
    """``camera`` turned by ``degrees`` about ``axis`` (its position kept)."""
    turn = rotation(axis, degrees)
    return dataclasses.replace(camera, xyaxes=np.concatenate([turn @ camera.xyaxes[:3],
                                                              turn @ camera.xyaxes[3:]]))


def shifted_camera(direction: np.ndarray, metres: float) -> WorldEdit:
    """The camera moved ``metres`` (on the reference table) along ``direction``."""
    unit = direction / np.linalg.norm(direction)
    return lambda ws: dataclasses.replace(
        ws, camera=dataclasses.replace(ws.camera, position=ws.camera.position + metres * ws.scale * unit))


# -- frames ------------------------------------------------------------------------------------
def noise(sigma: float) -> FrameEffect:
    """Gaussian noise of ``sigma`` grey levels (of 255)."""
    def effect(image: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        if sigma <= 0:
            return image
        noisy = image.astype(np.float32) + rng.normal(0.0, sigma, image.shape).astype(np.float32)
        return np.clip(np.rint(noisy), 0, 255).astype(np.uint8)
    return effect


def blur(sigma_px: float) -> FrameEffect:
    """Gaussian blur of ``sigma_px`` pixels."""
    return lambda image, rng: cv2.GaussianBlur(image, (0, 0), sigma_px) if sigma_px > 0 else image


def jpeg(quality: int) -> FrameEffect:
    """JPEG compression at ``quality`` (1-100), decoded again."""
    def effect(image: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        ok, data = cv2.imencode(".jpg", cv2.cvtColor(image, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, quality])
        if not ok:
            raise RuntimeError("cv2.imencode could not JPEG-compress a frame")
        return cv2.cvtColor(cv2.imdecode(data, cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
    return effect


# -- several as one ----------------------------------------------------------------------------
def compose_world(edits: list[WorldEdit]) -> WorldEdit | None:
    """``edits`` applied in order; None for none."""
    if not edits:
        return None
    def world(ws: Workspace) -> Workspace:
        for edit in edits:
            ws = edit(ws)
        return ws
    return world


def compose_spec(edits: list[SpecEdit]) -> SpecEdit | None:
    """``edits`` applied in order (each sees the scene as the ones before left it); None for none."""
    if not edits:
        return None
    def spec(s: mujoco.MjSpec, ws: Workspace) -> None:
        for edit in edits:
            edit(s, ws)
    return spec


def compose_frame(effects: list[FrameEffect]) -> FrameEffect | None:
    """``effects`` applied in order, on one random stream; None for none."""
    if not effects:
        return None
    def frame(image: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        for effect in effects:
            image = effect(image, rng)
        return image
    return frame
