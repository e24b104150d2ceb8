"""Changes of the simulated world: the robustness suite's scenes, severity sweeps and random rooms.

A :class:`Perturbation` changes the sim's *world* only: the scene MuJoCo builds (lights, the
table's colour or texture, the puck's shade and size, a distractor, the camera's pose, the
human's sleeve) and the frames its camera gives (noise, blur, JPEG compression). The robot's side
is never told: the driver keeps the nominal workspace for everything a real robot would know (the
puck's nominal size for the locator, the planner's geometry, the nominal intrinsics) and
calibrates its camera, and takes the background for arm removal, from the perturbed camera's own
image (frame effects included), as a real robot calibrates in its room. Chosen with the driver
spec ``sim+perturb=TEXT``.

Some change the world *during* the run instead (``light-ramp``, ``light-step``, ``flicker``,
``camera-knock``, ``shadow``, ``object-drop``), by the robot's frames or by simulated time.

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
``puck-size=F``             the puck's diameter x F (the robot is told the nominal one, and measures its own)
``noise=SIGMA``             Gaussian noise on every frame, SIGMA grey levels of 255
``blur=SIGMA_PX``           Gaussian blur on every frame
``jpeg=Q``                  every frame JPEG-compressed at quality Q (1-100) and decoded
``camera-shift=METRES``     the camera moved METRES x Workspace.scale along ``CAMERA_SHIFT_M``'s direction (recalibrate)
``camera-tilt=DEGREES``     the camera turned about ``CAMERA_TILT_AXIS`` (recalibrate)
--------------------------  ----------------------------------------------------------------
*during the run*            (``changes_over_time``: ``N``, ``K``, ``P`` are frames; ``Ns``: seconds)
``light-ramp=F:N``          every light (as built so far) scaled from 1 to F linearly over the
                            first N frames, then held at F
``light-step=F:K``          every light x F from frame K on (a lamp switched on: F > 1; off: F < 1)
``flicker=A:P``             every light x (1 + A sin(2 pi frame / P)), A < 1 (mains, a cloud)
``camera-knock=PX:DEG:K``   at frame K the camera moved parallel to its image plane so the grid's
                            centre moves PX pixels along ``KNOCK_IMAGE_DIRECTION``, and turned DEG
                            degrees about ``CAMERA_TILT_AXIS`` (about its own position); the robot
                            keeps its calibration
``shadow=D:K:N``            from frame K over N frames a shadow (light x (1 - D), soft edges, a
                            third of the table wide) passes across the table from the robot's
                            left (the image's left) to its right, then is gone
``object-drop=K``           at frame K a red 6 x 4 x 3.5 cm block is put down on the table beside
                            the grid's column 0 (on no cell), and stays
==========================  ================================================================

A *frame* is one call of the sim hardware's ``camera_frame()`` after the driver connected and
calibrated: each look the robot takes (``observe``, each puck sighting of an action, each watch
of the table) and each frame a bridge serves; the first is frame 0, and a frame served again
unchanged counts too. The calibration's captures of the empty scene (``empty_scene``, also a
recalibration's mid-run: it sees the room as it is then) and the test oracle's ``render()`` do
not count. ``Ns`` is N seconds of simulated time since frame 0; one part's moments share their
unit (``shadow=0.5:10s:4s``). Each driver counts its own frames, so every process of a run sees
the same room at the same frame; nothing is random (a ROS stand-in's camera node polls
``camera_frame()`` on a wall clock: there, use seconds). The robot is never told: the driver keeps
its nominal calibration. ``MujocoHardware.world_change_state()`` says what the changes have done
so far (tests and the evaluation's truth checks only), ``Perturbation.summary()`` names them
(``changes_over_time``).

A combination applies its parts' world edits (in order), then their spec edits in order (a part
sees the scene as the parts before it left it: ``lamp=...,light=0.5`` dims the lamp too), and
their frame effects in order; its changes over time start from the scene so built and multiply
(the lights), add up (the knocks) or overlap (the shadows), at most one ``object-drop``. It needs
what any part needs (its flags are the OR, its avoided cells the union). Its name is the text as
given, parts stripped of spaces.

Where a perturbation needs more than the changed world, it says so:
``recalibrate`` (the camera moved: run ``lfp calibrate`` through the perturbed driver and evaluate
with that calibration), ``demonstrations`` (sleeve-colour: the sleeve is only ever seen in the
human's demonstrations, so they are recorded again and the experts retrained on them), and
``avoid_cells`` (cells the object stands on: evaluations leave out the starts whose expert path
crosses them). Random rooms for collection are drawn in ``drivers/mujoco_sim/rooms.py`` and
written in this syntax.

This module is the catalogue (the names, the kinds and their parameters, how text parses);
``scene_edits`` holds the edits and frame effects they are made of.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from lfp_baxter.core.grid import Cell
from lfp_baxter.drivers.mujoco_sim import changes_over_time as over_time
from lfp_baxter.drivers.mujoco_sim import scene_edits as edits
from lfp_baxter.drivers.mujoco_sim.changes_over_time import Change, Moment
from lfp_baxter.drivers.mujoco_sim.scene_edits import FrameEffect, SpecEdit, WorldEdit, scale_lights, workspace_with
from lfp_baxter.robots.workspace import CameraConfig, Workspace

__all__ = ["CAMERA_SHIFT_M", "CAMERA_TILT_AXIS", "CAMERA_TILT_DEG", "DISTRACTOR_CELL", "KINDS", "KNOCK_IMAGE_DIRECTION",
           "MOMENT", "NOISE_SIGMA", "PERTURBATIONS", "SLEEVE_RGBA", "Kind", "Perturbation", "combine",
           "get_perturbation", "moved_camera", "scale_lights"]

# The distractor: a blue block on pushpull's middle row, which pushpull never uses; movetopos
# leaves out the 8 starts whose path runs along that row through it (see docs/results/robustness.md).
DISTRACTOR_CELL = Cell(7, 4)
# Lengths in metres are for the reference 4 cm cell, used times the table's Workspace.scale.
DISTRACTOR_SIZE_M = 0.03
DISTRACTOR_RGBA = (0.15, 0.30, 0.75, 1.0)
# camera-moved: 2.9 cm and 3.0 degrees, about a tilted axis (neither along the image's axes).
CAMERA_SHIFT_M = np.array([0.02, -0.015, 0.015])
CAMERA_TILT_DEG = 3.0
CAMERA_TILT_AXIS = np.array([0.6, 0.8, 0.0])
KNOCK_IMAGE_DIRECTION = (0.8, 0.6)  # camera-knock: the grid's image moves along this (u right, v down)
NOISE_SIGMA = 8.0  # grey levels of 255
BLUR_SIGMA_PX = 1.5
SLEEVE_RGBA = (0.15, 0.25, 0.55, 1.0)  # a blue sleeve on the upper arm and forearm; the hand stays bare
SPECKLE_DENSITY = 0.12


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
    over_time: tuple[Change, ...] = ()  # changes of the world during the run (changes_over_time)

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
                "recalibrate": self.recalibrate, "demonstrations": self.demonstrations,
                "changes_over_time": [c.name for c in self.over_time]}


def _tilted(camera: CameraConfig, degrees: float) -> CameraConfig:
    return edits.turned_camera(camera, CAMERA_TILT_AXIS, degrees)


def moved_camera(camera: CameraConfig, scale: float = 1.0) -> CameraConfig:
    """The camera shifted by ``CAMERA_SHIFT_M`` (times ``scale``, the table's ``Workspace.scale``)
    and turned by ``CAMERA_TILT_DEG``."""
    turned = _tilted(camera, CAMERA_TILT_DEG)
    return dataclasses.replace(turned, position=camera.position + CAMERA_SHIFT_M * scale)


PERTURBATIONS: dict[str, Perturbation] = {p.name: p for p in (
    Perturbation("light-dim", "every light at 60% (headlight and the overhead light)", spec=scale_lights(0.6)),
    Perturbation("light-bright", "every light at 135%", spec=scale_lights(1.35)),
    Perturbation("light-side", "the overhead light moved to the robot's left, 40 degrees above the table",
                 spec=edits.light_from_side),
    Perturbation("second-light", "a second lamp (30% diffuse) at the table's far right corner, 1.2 m up",
                 spec=edits.second_light),
    Perturbation("table-colour", "the table blue-grey (0.42, 0.45, 0.52) instead of brown (0.45, 0.38, 0.30)",
                 world=workspace_with(table_rgba=np.array([0.42, 0.45, 0.52, 1.0]))),
    Perturbation("table-texture", "the table speckled: its brown with darker flecks (12% of texels)",
                 spec=edits.speckle(SPECKLE_DENSITY)),
    Perturbation("puck-shade", "the puck dark grey (0.12) instead of near-black (0.02)",
                 world=workspace_with(puck_rgba=np.array([0.12, 0.12, 0.12, 1.0]))),
    Perturbation("puck-small", "the puck's diameter 10% smaller (32.4 mm); the robot assumes 36 mm",
                 world=workspace_with(puck_diameter=lambda ws: ws.puck_diameter * 0.9)),
    Perturbation("puck-large", "the puck's diameter 10% larger (39.6 mm); the robot assumes 36 mm",
                 world=workspace_with(puck_diameter=lambda ws: ws.puck_diameter * 1.1)),
    Perturbation("distractor", f"a blue 3 cm block standing on cell ({DISTRACTOR_CELL.x}, {DISTRACTOR_CELL.y})",
                 spec=edits.block("distractor", DISTRACTOR_CELL, DISTRACTOR_SIZE_M, DISTRACTOR_RGBA),
                 avoid_cells=(DISTRACTOR_CELL,)),
    Perturbation("noise", f"Gaussian noise on every camera frame, sigma {NOISE_SIGMA:g} grey levels",
                 frame=edits.noise(NOISE_SIGMA)),
    Perturbation("blur", f"Gaussian blur on every camera frame, sigma {BLUR_SIGMA_PX:g} px",
                 frame=edits.blur(BLUR_SIGMA_PX)),
    Perturbation("sleeve-colour", "the human demonstrator wears a blue sleeve (upper arm and forearm)",
                 spec=edits.sleeve(SLEEVE_RGBA), demonstrations=True),
    Perturbation("camera-moved", f"the camera moved {np.linalg.norm(CAMERA_SHIFT_M) * 100:.1f} cm and turned "
                 f"{CAMERA_TILT_DEG:g} degrees, then recalibrated from its image (lfp calibrate)",
                 world=workspace_with(camera=lambda ws: moved_camera(ws.camera, ws.scale)), recalibrate=True),
)}


# -- parametric kinds --------------------------------------------------------------------------
MOMENT = "moment"  # a field's fourth element: a frame count, or with a trailing 's' simulated seconds


@dataclass(frozen=True)
class Kind:
    """A parametric perturbation ``NAME=VALUE``: its numbers (``A:B:C``), each named and in range.
    A field ``(symbol, lo, hi, MOMENT)`` is a moment (``changes_over_time.Moment``): a whole
    number of frames, or ``Xs`` seconds of simulated time; one part's moments share their unit."""

    name: str
    what: str  # what the value sets, for messages
    fields: tuple[tuple, ...]  # (symbol, lo, hi) per number; (symbol, lo, hi, MOMENT) per moment
    make: Callable[..., Perturbation]  # (name, *numbers) -> the perturbation
    integer: bool = False

    @property
    def syntax(self) -> str:
        return f"{self.name}={':'.join(field[0] for field in self.fields)}"

    def parse(self, part: str, text: str) -> Perturbation:
        values = text.split(":")
        if len(values) != len(self.fields):
            raise ValueError(f"expected {self.syntax} ({self.what})")
        numbers = [self._number(value, *field) for value, field in zip(values, self.fields)]
        moments = [n for n in numbers if isinstance(n, Moment)]
        if len({m.seconds for m in moments}) > 1:
            symbols = " and ".join(f[0] for f in self.fields if len(f) > 3)
            raise ValueError(f"{symbols} must be all frames or all seconds, got {text!r} ({self.syntax}: {self.what})")
        return self.make(part, *numbers)

    def _number(self, value: str, symbol: str, lo: float, hi: float, moment: str | None = None):
        seconds = moment == MOMENT and value.endswith("s")
        try:
            number = float(value[:-1] if seconds else value)
        except ValueError:
            raise ValueError(f"{value!r} is not a number; expected {self.syntax} ({self.what})") from None
        whole = (self.integer or moment == MOMENT) and not seconds
        if not (math.isfinite(number) and lo <= number <= hi) or (whole and number != int(number)):
            if moment == MOMENT:
                allowed = f"a whole number of frames in {lo:g}..{hi:g}, or seconds ({lo:g}s..{hi:g}s)"
            else:
                allowed = f"{'a whole number in ' if whole else ''}{lo:g}..{hi:g}"
            raise ValueError(f"{symbol} must be {allowed}, got {value} ({self.syntax}: {self.what})")
        if moment == MOMENT:
            return Moment(number, seconds)
        return int(number) if self.integer else number


def _triple(values) -> str:
    return "(" + ", ".join(f"{v:g}" for v in values) + ")"


_RGB = (("R", 0.0, 1.0), ("G", 0.0, 1.0), ("B", 0.0, 1.0))
_LONGEST = 1e6  # frames, or seconds: a moment's upper bound
_DIRECTION = (("AZ", -360.0, 360.0), ("EL", 5.0, 90.0))

KINDS: dict[str, Kind] = {k.name: k for k in (
    Kind("light", "every light scaled by F", (("F", 0.05, 5.0),),
         lambda n, f: Perturbation(n, f"every light at {f * 100:g}%", spec=scale_lights(f))),
    Kind("tint", "every light's colour scaled per channel", (("R", 0.3, 2.0), ("G", 0.3, 2.0), ("B", 0.3, 2.0)),
         lambda n, *rgb: Perturbation(n, f"every light tinted {_triple(rgb)}", spec=scale_lights(np.array(rgb)))),
    Kind("light-from", "the overhead light from azimuth AZ, elevation EL degrees", _DIRECTION,
         lambda n, az, el: Perturbation(n, f"the overhead light from azimuth {az:g}, {el:g} degrees above the table",
                                        spec=edits.light_from(az, el))),
    Kind("lamp", "one more lamp from azimuth AZ, elevation EL degrees, diffuse F", (*_DIRECTION, ("F", 0.0, 2.0)),
         lambda n, az, el, f: Perturbation(n, f"a lamp ({f:g} diffuse) from azimuth {az:g}, {el:g} degrees above "
                                           "the table", spec=edits.lamp(az, el, f))),
    Kind("table-rgb", "the table's colour", _RGB,
         lambda n, *rgb: Perturbation(n, f"the table {_triple(rgb)}",
                                      world=workspace_with(table_rgba=np.array([*rgb, 1.0])))),
    Kind("table-speckle", "darker flecks on a share D of the table's texels", (("D", 0.001, 1.0),),
         lambda n, d: Perturbation(n, f"the table speckled ({d * 100:g}% of texels)", spec=edits.speckle(d))),
    Kind("puck-shade", "the puck's grey (nominal 0.02)", (("G", 0.0, 1.0),),
         lambda n, g: Perturbation(n, f"the puck grey {g:g}",
                                   world=workspace_with(puck_rgba=np.array([g, g, g, 1.0])))),
    Kind("puck-size", "the puck's diameter times F", (("F", 0.3, 2.0),),
         lambda n, f: Perturbation(n, f"the puck's diameter x {f:g}; the robot is told the nominal one",
                                   world=workspace_with(puck_diameter=lambda ws: ws.puck_diameter * f))),
    Kind("noise", "Gaussian noise on every frame, in grey levels", (("SIGMA", 0.0, 128.0),),
         lambda n, s: Perturbation(n, f"Gaussian noise on every camera frame, sigma {s:g} grey levels",
                                   frame=edits.noise(s))),
    Kind("blur", "Gaussian blur on every frame, in pixels", (("SIGMA_PX", 0.0, 20.0),),
         lambda n, s: Perturbation(n, f"Gaussian blur on every camera frame, sigma {s:g} px", frame=edits.blur(s))),
    Kind("jpeg", "every frame JPEG-compressed at quality Q", (("Q", 1, 100),),
         lambda n, q: Perturbation(n, f"every camera frame JPEG-compressed at quality {q}", frame=edits.jpeg(q)),
         integer=True),
    Kind("camera-shift", "the camera moved along a fixed oblique direction", (("METRES", -0.2, 0.2),),
         lambda n, m: Perturbation(n, f"the camera moved {m * 100:g} cm, then recalibrated from its image",
                                   world=edits.shifted_camera(CAMERA_SHIFT_M, m), recalibrate=True)),
    Kind("camera-tilt", "the camera turned about a fixed tilted axis", (("DEGREES", -20.0, 20.0),),
         lambda n, d: Perturbation(n, f"the camera turned {d:g} degrees, then recalibrated from its image",
                                   world=workspace_with(camera=lambda ws: _tilted(ws.camera, d)), recalibrate=True)),
    # -- changes during the run (changes_over_time): N, K, P frames, or Ns simulated seconds --
    Kind("light-ramp", "every light scaled from 1 to F linearly over the first N frames, then held at F",
         (("F", 0.05, 5.0), ("N", 1, _LONGEST, MOMENT)),
         lambda n, f, over: Perturbation(n, f"every light from 100% to {f * 100:g}% over the first {over}, then held",
                                         over_time=(over_time.LightRamp(n, f, over),))),
    Kind("light-step", "every light times F from frame K on", (("F", 0.05, 5.0), ("K", 0, _LONGEST, MOMENT)),
         lambda n, f, k: Perturbation(n, f"every light at {f * 100:g}% from {k.point()} on",
                                      over_time=(over_time.LightStep(n, f, k),))),
    Kind("flicker", "every light times 1 + A sin(2 pi frame / P)", (("A", 0.0, 0.95), ("P", 2, _LONGEST, MOMENT)),
         lambda n, a, p: Perturbation(n, f"every light flickering by {a * 100:g}% with a period of {p}",
                                      over_time=(over_time.Flicker(n, a, p),))),
    Kind("camera-knock", "at frame K the grid's image moved PX pixels and the camera turned DEG degrees",
         (("PX", 0.0, 50.0), ("DEG", -20.0, 20.0), ("K", 0, _LONGEST, MOMENT)),
         lambda n, px, deg, k: Perturbation(
             n, f"at {k.point()} the camera knocked: the grid's image moved {px:g} px, the camera turned {deg:g} "
                "degrees (the robot keeps its calibration)",
             over_time=(over_time.CameraKnock(n, px, deg, k, tuple(CAMERA_TILT_AXIS), KNOCK_IMAGE_DIRECTION),))),
    Kind("shadow", "from frame K over N frames a shadow of depth D passes across the table",
         (("D", 0.0, 1.0), ("K", 0, _LONGEST, MOMENT), ("N", 1, _LONGEST, MOMENT)),
         lambda n, d, k, over: Perturbation(
             n, f"from {k.point()} over {over} a shadow (light x {1 - d:g}, a third of the table wide) "
                "passes across the table", over_time=(over_time.Shadow(n, d, k, over),))),
    Kind("object-drop", "at frame K a red block put down beside the grid", (("K", 0, _LONGEST, MOMENT),),
         lambda n, k: Perturbation(n, f"at {k.point()} a red 6 x 4 cm block put down on the table beside the grid",
                                   spec=edits.dropped_object, over_time=(over_time.ObjectDrop(n, k),))),
)}


def combine(name: str, parts: list[Perturbation]) -> Perturbation:
    """The perturbation of all ``parts`` at once, called ``name`` (see the module docstring)."""
    if sum(isinstance(c, over_time.ObjectDrop) for p in parts for c in p.over_time) > 1:
        raise ValueError(f"bad perturbation {name!r}: at most one object-drop (there is one object to put down)")
    if len(parts) == 1:
        return dataclasses.replace(parts[0], name=name) if parts[0].name != name else parts[0]
    return Perturbation(
        name, "; ".join(p.description for p in parts),
        world=edits.compose_world([p.world for p in parts if p.world is not None]),
        spec=edits.compose_spec([p.spec for p in parts if p.spec is not None]),
        frame=edits.compose_frame([p.frame for p in parts if p.frame is not None]),
        avoid_cells=tuple(dict.fromkeys(c for p in parts for c in p.avoid_cells)),
        recalibrate=any(p.recalibrate for p in parts), demonstrations=any(p.demonstrations for p in parts),
        over_time=tuple(c for p in parts for c in p.over_time))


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
