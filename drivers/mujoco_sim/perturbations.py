"""Changes of the simulated world: the robustness suite's scenes, severity sweeps and random rooms.

A :class:`Perturbation` changes the sim's *world* only: the scene MuJoCo builds (lights, the
table's colour or texture, the puck's shade and size, a distractor, the camera's pose, the
human's sleeve) and the frames its camera gives (noise, blur, JPEG compression). The robot's side
is never told: the driver keeps the nominal workspace for everything a real robot would know (the
puck's nominal size for the locator, the planner's geometry, the nominal intrinsics) and
calibrates its camera, and takes the background for arm removal, from the perturbed camera's own
image (frame effects included), as a real robot calibrates in its room. Chosen with the driver
spec ``sim+perturb=TEXT``.

``TEXT`` is one part or several joined by commas (no ``+``, so it sits inside a driver spec):
``sim+perturb=light=0.6,noise=8,camera-moved``. Each part is a name (``PERTURBATIONS``, the
suite's 14 scenes) or ``KIND=VALUE`` (``KINDS``; a triple is written ``A:B:C``):

==========================  ================================================================
``light=F``                 every light (headlight and lamps, as built so far) scaled by F
``tint=R:G:B``              every light's colour scaled per channel (colour temperature)
``light-from=AZ:EL``        the overhead light moved to come from azimuth AZ degrees (from the
                            robot's forward +x towards its left +y) and EL degrees above the table
``lamp=AZ:EL:F``            one more lamp from that direction, diffuse F (the overhead light's: 0.45)
``table-rgb=R:G:B``         the table's colour
``table-speckle=D``         the table speckled with darker flecks, D the share of texels
``puck-shade=G``            the puck grey G (nominal 0.02)
``puck-size=F``             the puck's diameter x F (the robot still assumes the nominal one)
``noise=SIGMA``             Gaussian noise on every frame, SIGMA grey levels of 255
``blur=SIGMA_PX``           Gaussian blur on every frame
``jpeg=Q``                  every frame JPEG-compressed at quality Q (1-100) and decoded
``camera-shift=METRES``     the camera moved that far along ``CAMERA_SHIFT_M``'s direction (recalibrate)
``camera-tilt=DEGREES``     the camera turned about ``CAMERA_TILT_AXIS`` (recalibrate)
==========================  ================================================================

A combination applies its parts' world edits (in order), then their spec edits in order (a part
sees the scene as the parts before it left it: ``lamp=...,light=0.5`` dims the lamp too), and
their frame effects in order; it needs what any part needs (its flags are the OR, its avoided
cells the union). Its name is the text as given, parts stripped of spaces.

Where a perturbation needs more than the changed world, it says so:
``recalibrate`` (the camera moved: run ``lfp calibrate`` through the perturbed driver and evaluate
with that calibration), ``demonstrations`` (sleeve-colour: the sleeve is only ever seen in the
human's demonstrations, so they are recorded again and the experts retrained on them), and
``avoid_cells`` (cells the object stands on: evaluations leave out the starts whose expert path
crosses them). Random rooms for collection are drawn in ``drivers/mujoco_sim/rooms.py`` and
written in this syntax.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass

import cv2
import mujoco
import numpy as np

from lfp_baxter.core.grid import Cell
from lfp_baxter.robots.scene import HUMAN_BODY
from lfp_baxter.robots.workspace import CameraConfig, Workspace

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
SPECKLE_DENSITY = 0.12
LIGHT_DISTANCE_M = 1.96  # a moved light or a lamp: this far from the grid's centre (light-side's distance)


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


def _light_position(ws: Workspace, azimuth_deg: float, elevation_deg: float) -> tuple[list, list]:
    az, el = np.radians(azimuth_deg), np.radians(elevation_deg)
    target = np.array([*ws.grid_centre_xy, ws.table_top_z])
    position = target + LIGHT_DISTANCE_M * np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    return list(position), _aimed(position, target)


def _light_from(azimuth_deg: float, elevation_deg: float) -> SpecEdit:
    def edit(spec: mujoco.MjSpec, ws: Workspace) -> None:
        spec.light("top").pos, spec.light("top").dir = _light_position(ws, azimuth_deg, elevation_deg)
    return edit


def _lamp(azimuth_deg: float, elevation_deg: float, diffuse: float) -> SpecEdit:
    def edit(spec: mujoco.MjSpec, ws: Workspace) -> None:
        position, direction = _light_position(ws, azimuth_deg, elevation_deg)
        spec.worldbody.add_light(name=f"lamp{len(spec.lights)}", pos=position, dir=direction,
                                 diffuse=[diffuse] * 3, specular=[0, 0, 0], castshadow=False, cutoff=60)
    return edit


# -- table, puck, distractor, human ------------------------------------------------------------
def _speckle(density: float) -> SpecEdit:
    # A speckled surface (as a laminate or worn wood): the table's colour with darker flecks.
    def edit(spec: mujoco.MjSpec, ws: Workspace) -> None:
        base = np.asarray(ws.table_rgba[:3])
        spec.add_texture(name="table_speckle", type=mujoco.mjtTexture.mjTEXTURE_2D,
                         builtin=mujoco.mjtBuiltin.mjBUILTIN_FLAT, mark=mujoco.mjtMark.mjMARK_RANDOM,
                         random=density, rgb1=list(base), rgb2=list(base), markrgb=list(base * 0.6),
                         width=512, height=512)
        material = spec.add_material(name="table_speckle", texrepeat=[3, 3], texuniform=True)
        material.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "table_speckle"
        table = spec.geom("table")
        table.material = "table_speckle"
        table.rgba = [1, 1, 1, 1]
    return edit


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


def _turned(camera: CameraConfig, degrees: float) -> CameraConfig:
    rotation = _rotation(CAMERA_TILT_AXIS, degrees)
    return dataclasses.replace(camera, xyaxes=np.concatenate([rotation @ camera.xyaxes[:3],
                                                              rotation @ camera.xyaxes[3:]]))


def moved_camera(camera: CameraConfig) -> CameraConfig:
    """The camera shifted by ``CAMERA_SHIFT_M`` and turned by ``CAMERA_TILT_DEG``."""
    turned = _turned(camera, CAMERA_TILT_DEG)
    return dataclasses.replace(turned, position=camera.position + CAMERA_SHIFT_M)


def _shifted_camera(metres: float) -> WorldEdit:
    direction = CAMERA_SHIFT_M / np.linalg.norm(CAMERA_SHIFT_M)
    return lambda ws: dataclasses.replace(
        ws, camera=dataclasses.replace(ws.camera, position=ws.camera.position + metres * direction))


# -- frames ------------------------------------------------------------------------------------
def _noise_of(sigma: float) -> FrameEffect:
    def effect(image: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        if sigma <= 0:
            return image
        noisy = image.astype(np.float32) + rng.normal(0.0, sigma, image.shape).astype(np.float32)
        return np.clip(np.rint(noisy), 0, 255).astype(np.uint8)
    return effect


def _blur_of(sigma_px: float) -> FrameEffect:
    return lambda image, rng: cv2.GaussianBlur(image, (0, 0), sigma_px) if sigma_px > 0 else image


def _jpeg_of(quality: int) -> FrameEffect:
    def effect(image: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        ok, data = cv2.imencode(".jpg", cv2.cvtColor(image, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, quality])
        if not ok:
            raise RuntimeError("cv2.imencode could not JPEG-compress a frame")
        return cv2.cvtColor(cv2.imdecode(data, cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
    return effect


_noise = _noise_of(NOISE_SIGMA)
_blur = _blur_of(BLUR_SIGMA_PX)
_table_texture = _speckle(SPECKLE_DENSITY)


PERTURBATIONS: dict[str, Perturbation] = {p.name: p for p in (
    Perturbation("light-dim", "every light at 60% (headlight and the overhead light)", spec=scale_lights(0.6)),
    Perturbation("light-bright", "every light at 135%", spec=scale_lights(1.35)),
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


# -- parametric kinds --------------------------------------------------------------------------
@dataclass(frozen=True)
class Kind:
    """A parametric perturbation ``NAME=VALUE``: its numbers (``A:B:C``), each named and in range."""

    name: str
    what: str  # what the value sets, for messages
    fields: tuple[tuple[str, float, float], ...]  # (symbol, lo, hi) per number
    make: Callable[..., Perturbation]  # (name, *numbers) -> the perturbation
    integer: bool = False

    @property
    def syntax(self) -> str:
        return f"{self.name}={':'.join(symbol for symbol, _, _ in self.fields)}"

    def parse(self, part: str, text: str) -> Perturbation:
        values = text.split(":")
        if len(values) != len(self.fields):
            raise ValueError(f"expected {self.syntax} ({self.what})")
        numbers = []
        for value, (symbol, lo, hi) in zip(values, self.fields):
            try:
                number = float(value)
            except ValueError:
                raise ValueError(f"{value!r} is not a number; expected {self.syntax} ({self.what})") from None
            if not (math.isfinite(number) and lo <= number <= hi) or (self.integer and number != int(number)):
                whole = "a whole number in " if self.integer else ""
                raise ValueError(f"{symbol} must be {whole}{lo:g}..{hi:g}, got {value} ({self.syntax}: {self.what})")
            numbers.append(int(number) if self.integer else number)
        return self.make(part, *numbers)


def _triple(values) -> str:
    return "(" + ", ".join(f"{v:g}" for v in values) + ")"


_RGB = (("R", 0.0, 1.0), ("G", 0.0, 1.0), ("B", 0.0, 1.0))
_DIRECTION = (("AZ", -360.0, 360.0), ("EL", 5.0, 90.0))

KINDS: dict[str, Kind] = {k.name: k for k in (
    Kind("light", "every light scaled by F", (("F", 0.05, 5.0),),
         lambda n, f: Perturbation(n, f"every light at {f * 100:g}%", spec=scale_lights(f))),
    Kind("tint", "every light's colour scaled per channel", (("R", 0.3, 2.0), ("G", 0.3, 2.0), ("B", 0.3, 2.0)),
         lambda n, *rgb: Perturbation(n, f"every light tinted {_triple(rgb)}", spec=scale_lights(np.array(rgb)))),
    Kind("light-from", "the overhead light from azimuth AZ, elevation EL degrees", _DIRECTION,
         lambda n, az, el: Perturbation(n, f"the overhead light from azimuth {az:g}, {el:g} degrees above the table",
                                        spec=_light_from(az, el))),
    Kind("lamp", "one more lamp from azimuth AZ, elevation EL degrees, diffuse F", (*_DIRECTION, ("F", 0.0, 2.0)),
         lambda n, az, el, f: Perturbation(n, f"a lamp ({f:g} diffuse) from azimuth {az:g}, {el:g} degrees above "
                                           "the table", spec=_lamp(az, el, f))),
    Kind("table-rgb", "the table's colour", _RGB,
         lambda n, *rgb: Perturbation(n, f"the table {_triple(rgb)}", world=_world(table_rgba=np.array([*rgb, 1.0])))),
    Kind("table-speckle", "darker flecks on a share D of the table's texels", (("D", 0.001, 1.0),),
         lambda n, d: Perturbation(n, f"the table speckled ({d * 100:g}% of texels)", spec=_speckle(d))),
    Kind("puck-shade", "the puck's grey (nominal 0.02)", (("G", 0.0, 1.0),),
         lambda n, g: Perturbation(n, f"the puck grey {g:g}", world=_world(puck_rgba=np.array([g, g, g, 1.0])))),
    Kind("puck-size", "the puck's diameter times F", (("F", 0.3, 2.0),),
         lambda n, f: Perturbation(n, f"the puck's diameter x {f:g}; the robot assumes the nominal one",
                                   world=_world(puck_diameter=lambda ws: ws.puck_diameter * f))),
    Kind("noise", "Gaussian noise on every frame, in grey levels", (("SIGMA", 0.0, 128.0),),
         lambda n, s: Perturbation(n, f"Gaussian noise on every camera frame, sigma {s:g} grey levels",
                                   frame=_noise_of(s))),
    Kind("blur", "Gaussian blur on every frame, in pixels", (("SIGMA_PX", 0.0, 20.0),),
         lambda n, s: Perturbation(n, f"Gaussian blur on every camera frame, sigma {s:g} px", frame=_blur_of(s))),
    Kind("jpeg", "every frame JPEG-compressed at quality Q", (("Q", 1, 100),),
         lambda n, q: Perturbation(n, f"every camera frame JPEG-compressed at quality {q}", frame=_jpeg_of(q)),
         integer=True),
    Kind("camera-shift", "the camera moved along a fixed oblique direction", (("METRES", -0.2, 0.2),),
         lambda n, m: Perturbation(n, f"the camera moved {m * 100:g} cm, then recalibrated from its image",
                                   world=_shifted_camera(m), recalibrate=True)),
    Kind("camera-tilt", "the camera turned about a fixed tilted axis", (("DEGREES", -20.0, 20.0),),
         lambda n, d: Perturbation(n, f"the camera turned {d:g} degrees, then recalibrated from its image",
                                   world=_world(camera=lambda ws: _turned(ws.camera, d)), recalibrate=True)),
)}


def _compose_world(edits: list[WorldEdit]) -> WorldEdit | None:
    if not edits:
        return None
    def world(ws: Workspace) -> Workspace:
        for edit in edits:
            ws = edit(ws)
        return ws
    return world


def _compose_spec(edits: list[SpecEdit]) -> SpecEdit | None:
    if not edits:
        return None
    def spec(s: mujoco.MjSpec, ws: Workspace) -> None:
        for edit in edits:
            edit(s, ws)
    return spec


def _compose_frame(effects: list[FrameEffect]) -> FrameEffect | None:
    if not effects:
        return None
    def frame(image: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        for effect in effects:
            image = effect(image, rng)
        return image
    return frame


def combine(name: str, parts: list[Perturbation]) -> Perturbation:
    """The perturbation of all ``parts`` at once, called ``name`` (see the module docstring)."""
    if len(parts) == 1:
        return dataclasses.replace(parts[0], name=name) if parts[0].name != name else parts[0]
    return Perturbation(
        name, "; ".join(p.description for p in parts),
        world=_compose_world([p.world for p in parts if p.world is not None]),
        spec=_compose_spec([p.spec for p in parts if p.spec is not None]),
        frame=_compose_frame([p.frame for p in parts if p.frame is not None]),
        avoid_cells=tuple(dict.fromkeys(c for p in parts for c in p.avoid_cells)),
        recalibrate=any(p.recalibrate for p in parts), demonstrations=any(p.demonstrations for p in parts))


def _known() -> str:
    return (f"known: {', '.join(PERTURBATIONS)}; parametric: {', '.join(k.syntax for k in KINDS.values())}; "
            "several joined by ','")


def get_perturbation(text: str) -> Perturbation:
    """The perturbation ``text`` names: a name, ``KIND=VALUE``, or several joined by commas
    (see the module docstring); a ValueError naming the bad part and the known ones otherwise."""
    if not isinstance(text, str) or not text.strip():
        raise ValueError(f"no perturbation given ({text!r}); {_known()}")
    if "+" in text:
        raise ValueError(f"bad perturbation {text!r}: '+' separates driver options; join parts with ','")
    parts = [part.strip() for part in text.split(",")]
    perturbations = []
    for part in parts:
        kind, equals, value = part.partition("=")
        try:
            if not part:
                raise ValueError("an empty part")
            if not equals:
                if part not in PERTURBATIONS:
                    raise ValueError(f"unknown perturbation {part!r}")
                perturbations.append(PERTURBATIONS[part])
            elif kind in KINDS:
                perturbations.append(KINDS[kind].parse(part, value))
            else:
                raise ValueError(f"unknown parametric perturbation {kind!r}")
        except ValueError as error:
            where = "" if len(parts) == 1 else f" in {text!r}"
            raise ValueError(f"bad perturbation part {part!r}{where}: {error}; {_known()}") from None
    return combine(",".join(parts), perturbations)
