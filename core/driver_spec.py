"""Which robot to drive: the ``--driver`` string, parsed once into a typed spec.

``sim`` (default)        the MuJoCo simulation: real arm motion, the arm removed from the
                         robot's images by the robot model and the calibrated camera
``sim+kinematic``        the puck placed directly, no arm motion (fast, experiments only)
``sim+robot-hidden``     the robot hidden by the renderer instead of removed: the oracle that
                         arm removal is checked against (combines with ``+kinematic``)
``sim+robot=NAME``       another robot of the catalogue simulated (``robots/NAME/robot.toml``;
                         default ``baxter``); combines with the others. The name is checked
                         when the sim opens (an unknown one names the catalogue's robots)
``sim+perturb=NAME``     the simulated world changed one way (light, table, puck, a distractor,
                         image noise or blur, the human's sleeve, the camera moved): the names
                         in ``drivers/mujoco_sim/perturbations.py``; combines with the others.
                         Also parametric (``light=0.6``, ``noise=4``, ``camera-tilt=2``, ...) and
                         several at once, joined by commas: ``sim+perturb=light=0.6,noise=8,camera-moved``
                         (at most one ``perturb=``)
``zenoh://HOST:PORT[/ROBOT_ID][?config=FILE]``  a Baxter (or ``lfp bridge``) behind a Zenoh
                         bridge listening at tcp/HOST:PORT, robot id ``baxter`` unless given;
                         ``config``: a whole Zenoh JSON5 config instead (TLS, access control;
                         docs/zenoh_protocol.md)

``parse_driver_spec`` checks the syntax only (a perturbation's name is checked by the sim that
builds it), so the learning side can parse a spec without importing any backend.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

__all__ = ["DEFAULT_DRIVER", "DEFAULT_SIM_ROBOT", "KNOWN_DRIVERS", "ROBOT_ID_PATTERN", "DriverSpec", "SimSpec", "ZenohSpec", "parse_driver_spec"]

DEFAULT_DRIVER = "sim"
KNOWN_DRIVERS = ("sim", "sim+kinematic", "sim+robot-hidden", "sim+kinematic+robot-hidden", "sim+robot=NAME",
                 "sim+perturb=NAME[,NAME|KIND=VALUE...]", "zenoh://HOST:PORT[/ROBOT_ID][?config=FILE]")
DEFAULT_SIM_ROBOT = "baxter"  # = lfp_baxter.robots.description.DEFAULT_ROBOT (core imports no robots; a test holds them equal)
_ZENOH_FORM = "zenoh://HOST:PORT[/ROBOT_ID][?config=FILE]"
# A robot id: one Zenoh key chunk (docs/zenoh_protocol.md §2); the wire's ids (§4) are the same.
ROBOT_ID_PATTERN = r"[A-Za-z0-9_-]{1,64}"
_ROBOT_ID = re.compile(ROBOT_ID_PATTERN)
_ROBOT_NAME = re.compile(r"[A-Za-z0-9_-]{1,64}")


@dataclass(frozen=True)
class SimSpec:
    """The MuJoCo simulation: ``motion`` "arm" or "kinematic", ``robot_images`` "removed" or
    "hidden" (the renderer's oracle), a change of the simulated world, if any, and the robot of
    the catalogue simulated."""

    motion: str = "arm"
    robot_images: str = "removed"
    perturbation: str | None = None
    robot: str = DEFAULT_SIM_ROBOT

    @property
    def text(self) -> str:
        parts = ["sim"] + (["kinematic"] if self.motion == "kinematic" else []) \
            + (["robot-hidden"] if self.robot_images == "hidden" else []) \
            + ([f"robot={self.robot}"] if self.robot != DEFAULT_SIM_ROBOT else []) \
            + ([f"perturb={self.perturbation}"] if self.perturbation else [])
        return "+".join(parts)


@dataclass(frozen=True)
class ZenohSpec:
    """A robot behind a Zenoh bridge at tcp/``host``:``port``, robot ``robot_id``."""

    host: str
    port: int
    robot_id: str = "baxter"
    config_file: Path | None = None  # a whole Zenoh JSON5 config instead (TLS, access control)

    @property
    def endpoint(self) -> str:
        return f"tcp/{self.host}:{self.port}"

    @property
    def text(self) -> str:
        query = f"?config={self.config_file}" if self.config_file is not None else ""
        return f"zenoh://{self.host}:{self.port}/{self.robot_id}{query}"


DriverSpec = SimSpec | ZenohSpec


def parse_driver_spec(spec: str | SimSpec | ZenohSpec) -> SimSpec | ZenohSpec:
    """The typed spec of a ``--driver`` string (a spec is returned as it is); ValueError naming
    what is wrong and the forms that are known."""
    if isinstance(spec, (SimSpec, ZenohSpec)):
        return spec
    if not isinstance(spec, str):
        raise ValueError(f"a driver spec is a string, got {type(spec).__name__}")
    if spec.startswith("zenoh://"):
        return _parse_zenoh(spec)
    backend, *options = spec.split("+")
    if backend != "sim":
        raise ValueError(f"unknown driver {spec!r}; expected one of: {', '.join(KNOWN_DRIVERS)}")
    perturbations = [o.partition("=")[2] for o in options if o.startswith("perturb=")]
    robots = [o.partition("=")[2] for o in options if o.startswith("robot=")]
    flags = [o for o in options if not o.startswith(("perturb=", "robot="))]
    if len(perturbations) > 1 or "" in perturbations:
        raise ValueError(f"bad sim options in {spec!r}: at most one perturb=NAME, with a name "
                         "(several perturbations: perturb=A,B,C)")
    if len(robots) > 1 or not all(_ROBOT_NAME.fullmatch(r) for r in robots):
        raise ValueError(f"bad sim options in {spec!r}: at most one robot=NAME, NAME a robot of the catalogue "
                         "(a folder of robots/: letters, digits, _ and -)")
    unknown = sorted(set(flags) - {"arm", "kinematic", "robot-hidden"})
    if unknown or {"arm", "kinematic"} <= set(flags) or len(set(flags)) != len(flags):
        raise ValueError(f"bad sim options in {spec!r}; expected any of: {', '.join(KNOWN_DRIVERS)}")
    return SimSpec(motion="kinematic" if "kinematic" in flags else "arm",
                   robot_images="hidden" if "robot-hidden" in flags else "removed",
                   perturbation=perturbations[0] if perturbations else None,
                   robot=robots[0] if robots else DEFAULT_SIM_ROBOT)


def _parse_zenoh(spec: str) -> ZenohSpec:
    location, _, query = spec.removeprefix("zenoh://").partition("?")
    address, _, robot_id = location.partition("/")
    host, _, port_text = address.rpartition(":")
    if not host or not port_text.isdigit() or not 1 <= int(port_text) <= 65535:
        raise ValueError(f"bad driver {spec!r}: HOST:PORT with a port in 1..65535 needed; expected {_ZENOH_FORM}")
    options = dict(part.partition("=")[::2] for part in query.split("&") if part)
    if set(options) - {"config"}:
        raise ValueError(f"bad driver {spec!r}: unknown option(s) {sorted(set(options) - {'config'})}; "
                         f"expected {_ZENOH_FORM}")
    robot_id = robot_id or "baxter"
    if not _ROBOT_ID.fullmatch(robot_id):
        raise ValueError(f"bad driver {spec!r}: robot id {robot_id!r} must be 1-64 of A-Z a-z 0-9 _ -")
    config = Path(options["config"]) if options.get("config") else None
    if config is not None and not config.is_file():
        raise ValueError(f"bad driver {spec!r}: no Zenoh config file at {config}")
    return ZenohSpec(host=host, port=int(port_text), robot_id=robot_id, config_file=config)
