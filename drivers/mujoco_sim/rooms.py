"""Random rooms: each episode of a collection recorded in a world of its own.

``lfp collect --randomise-rooms [--room-seed N]`` records every episode in a room drawn by
:func:`random_room` from a random stream keyed by (room seed, episode name), so a room is the
same whatever else is collected and in whatever order. A room is plain data (the episode's
manifest keeps it as ``room``) and becomes a perturbation (``drivers/mujoco_sim/perturbations.py``)
by :func:`room_perturbation`, in the ``sim+perturb=...`` syntax, so a room can be opened again
by hand. As for any perturbation the robot's side keeps the nominal workspace and calibrates from
the room's own empty-scene image at connect (frame effects included); the camera's pose is never
changed.

What a room draws (uniform unless said):

=================  ===========================================================================
``light``          every light's level, 0.4..1.7 of the nominal
``tint``           colour temperature: red x (1 + w), blue x (1 - w), w in -0.15..0.15; green
                   x (1 + g), g in -0.03..0.03
``lights``         1..3 lights: the overhead one moved to azimuth -180..180 degrees, elevation
                   45..90; each further lamp from azimuth -180..180, elevation 30..70, diffuse
                   0.1..0.3 (the overhead light's is 0.45)
``table_rgb``      one of ``TABLE_COLOURS`` (browns, greys, a blue-grey, a green, beige), each
                   channel moved by -0.04..0.04
``table_speckle``  half the rooms: darker flecks on 4..25 % of the texels; else 0 (plain)
``noise``          camera noise sigma 0..12 grey levels
``blur``           0..2 px
``jpeg``           JPEG quality 60..100
``puck_shade``     the puck's grey 0.02..0.35, and at most ``PUCK_CONTRAST`` of the table's darkest
                   channel (of its flecks' where speckled): a grey puck on a table of its own
                   shade is no puck a camera can find
``puck_size``      the puck's diameter 0.85..1.15 of the nominal
=================  ===========================================================================

A room the camera could not work in is drawn again (from the same stream, so still reproducible):
by a Lambert model of the table's centre (headlight ambient and diffuse 0.35 each, plus each
light's diffuse times the sine of its elevation, times ``light`` and ``tint``), the table's
brightest channel must stay below ``MAX_TABLE_LEVEL`` (a saturated table hides the white grid
lines the calibration finds) and the table must read at least ``10 + 4 * noise`` grey levels
brighter than the puck (the locator tells the puck from the noise).

Numbers are rounded (4 decimals) so the room, its manifest entry and its perturbation text say
exactly the same.
"""

from __future__ import annotations

import hashlib

import numpy as np

from lfp_baxter.drivers.mujoco_sim.scene_edits import FLECK_SHADE

ROOM_VERSION = 1  # bump when the draw changes: every recorded room is then stale
PUCK_CONTRAST = 0.6
MAX_TABLE_LEVEL = 235.0  # grey levels of 255
HEADLIGHT = 0.7  # the headlight's ambient + diffuse (robots/scene.py)

TABLE_COLOURS: dict[str, tuple[float, float, float]] = {
    "brown": (0.45, 0.38, 0.30),
    "light-wood": (0.60, 0.49, 0.36),
    "dark-wood": (0.34, 0.26, 0.19),
    "grey": (0.45, 0.45, 0.45),
    "light-grey": (0.62, 0.62, 0.60),
    "blue-grey": (0.42, 0.45, 0.52),
    "green": (0.30, 0.42, 0.32),
    "beige": (0.68, 0.62, 0.52),
}


def _stream(seed: int, episode: str) -> np.random.Generator:
    # A stable key of the name (Python's hash() is salted per process).
    name_key = int.from_bytes(hashlib.sha256(episode.encode("utf-8")).digest()[:8], "little")
    return np.random.default_rng(np.random.SeedSequence([ROOM_VERSION, int(seed), name_key]))


def _r(value: float) -> float:
    return round(float(value), 4)


def random_room(seed: int, episode: str) -> dict:
    """The room ``episode`` is recorded in under room seed ``seed``: plain data (module docstring)."""
    if not isinstance(seed, (int, np.integer)) or isinstance(seed, bool) or seed < 0:
        raise ValueError(f"a room seed is a whole number >= 0, got {seed!r}")
    rng = _stream(seed, episode)
    while True:
        room = _draw(rng, int(seed))
        if workable(room):
            return room


def _levels(room: dict, rgb) -> np.ndarray:
    """Per channel, grey levels of a surface of colour ``rgb`` at the grid's centre (Lambert)."""
    illumination = HEADLIGHT + sum(light["diffuse"] * np.sin(np.radians(light["elevation_deg"]))
                                   for light in room["lights"])
    return 255.0 * np.asarray(rgb, dtype=float) * np.asarray(room["tint"]) * room["light"] * illumination


def workable(room: dict) -> bool:
    """Whether the camera can calibrate and find the puck in ``room`` (module docstring)."""
    table = _levels(room, room["table_rgb"])
    puck = _levels(room, [room["puck_shade"]] * 3)
    return table.max() <= MAX_TABLE_LEVEL and (table - puck).mean() >= 10 + 4 * room["noise"]


def _draw(rng: np.random.Generator, seed: int) -> dict:
    warmth, green = rng.uniform(-0.15, 0.15), rng.uniform(-0.03, 0.03)
    count = int(rng.integers(1, 4))
    lights = [{"azimuth_deg": _r(rng.uniform(-180, 180)), "elevation_deg": _r(rng.uniform(45, 90)), "diffuse": 0.45}]
    for _ in range(count - 1):
        lights.append({"azimuth_deg": _r(rng.uniform(-180, 180)), "elevation_deg": _r(rng.uniform(30, 70)),
                       "diffuse": _r(rng.uniform(0.1, 0.3))})
    colour = list(TABLE_COLOURS)[int(rng.integers(len(TABLE_COLOURS)))]
    table = np.clip(np.array(TABLE_COLOURS[colour]) + rng.uniform(-0.04, 0.04, 3), 0.0, 1.0)
    speckle = _r(rng.uniform(0.04, 0.25)) if rng.random() < 0.5 else 0.0
    darkest = float(table.min()) * (FLECK_SHADE if speckle else 1.0)
    return {
        "version": ROOM_VERSION,
        "seed": seed,
        "light": _r(rng.uniform(0.4, 1.7)),
        "tint": [_r(1 + warmth), _r(1 + green), _r(1 - warmth)],
        "lights": lights,
        "table_colour": colour,
        "table_rgb": [_r(c) for c in table],
        "table_speckle": speckle,
        "noise": _r(rng.uniform(0.0, 12.0)),
        "blur": _r(rng.uniform(0.0, 2.0)),
        "jpeg": int(rng.integers(60, 101)),
        "puck_shade": _r(0.02 + rng.random() * (min(0.35, PUCK_CONTRAST * darkest) - 0.02)),
        "puck_size": _r(rng.uniform(0.85, 1.15)),
    }


def room_perturbation(room: dict) -> str:
    """The room as a perturbation's text (``sim+perturb=TEXT``).

    The lamps come before ``light`` and ``tint`` so those scale every light; the frame effects
    in a camera's order: the lens blurs, the sensor adds noise, the encoder compresses."""
    def n(value) -> str:
        return repr(float(value)) if not float(value).is_integer() else str(int(value))

    main, *lamps = room["lights"]
    parts = [f"light-from={n(main['azimuth_deg'])}:{n(main['elevation_deg'])}"]
    parts += [f"lamp={n(lamp['azimuth_deg'])}:{n(lamp['elevation_deg'])}:{n(lamp['diffuse'])}" for lamp in lamps]
    parts += [f"light={n(room['light'])}", "tint=" + ":".join(n(c) for c in room["tint"]),
              "table-rgb=" + ":".join(n(c) for c in room["table_rgb"])]
    if room["table_speckle"] > 0:
        parts.append(f"table-speckle={n(room['table_speckle'])}")
    parts += [f"puck-shade={n(room['puck_shade'])}", f"puck-size={n(room['puck_size'])}",
              f"blur={n(room['blur'])}", f"noise={n(room['noise'])}", f"jpeg={int(room['jpeg'])}"]
    return ",".join(parts)
