"""Open the robot a driver spec names (``lfp_baxter.core.driver_spec``), and the backends ``lfp bridge``
serves (``BRIDGE_BACKENDS``): the composition of a backend.

Backends are imported only when chosen, so callers never pay for (or depend on) the others.
"""

from __future__ import annotations

import argparse
import importlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType

from lfp_baxter.core.driver_spec import DEFAULT_DRIVER, KNOWN_DRIVERS, SimSpec, ZenohSpec, parse_driver_spec
from lfp_baxter.drivers.driver_interface import RobotDriver
from lfp_baxter.robots.description import DEFAULT_ROBOT, load_robot

__all__ = ["BRIDGE_BACKENDS", "DEFAULT_BRIDGE_BACKEND", "DEFAULT_DRIVER", "KNOWN_DRIVERS", "BridgeBackend",
           "add_bridge_arguments", "bridge_for", "bridge_robot", "check_bridge_arguments", "open_driver"]


def open_driver(spec: str | SimSpec | ZenohSpec = DEFAULT_DRIVER, calibration_dir: str | Path | None = None,
                operator: Callable[[str], None] | None = None) -> RobotDriver:
    """A configured (not yet connected) driver for ``spec`` (a string or a parsed spec).

    ``calibration_dir``: a camera calibration written by ``lfp calibrate``; without one the
    simulation calibrates its camera when it connects. ``operator``: asked (with what to do) when
    a real robot needs a person, e.g. to clear the table for the empty scene; the sim needs none.
    """
    parsed = parse_driver_spec(spec)
    calibration = Path(calibration_dir) if calibration_dir is not None else None
    if isinstance(parsed, ZenohSpec):  # each backend imported here, when chosen (see above)
        from lfp_baxter.drivers.zenoh_remote.client.driver import ZenohConfig, ZenohDriver

        return ZenohDriver(ZenohConfig.from_spec(parsed, calibration_dir=calibration, operator=operator))
    from lfp_baxter.drivers.mujoco_sim import MujocoSimDriver, SimConfig

    return MujocoSimDriver(SimConfig(motion=parsed.motion, robot_images=parsed.robot_images,
                                     calibration_dir=calibration, perturbation=parsed.perturbation,
                                     robot=parsed.robot))


# -- bridge backends: what ``lfp bridge --backend NAME`` serves ---------------------------------
@dataclass(frozen=True)
class BridgeBackend:
    """A robot ``lfp bridge`` can serve: ``module`` (imported when the command line is built: it
    must import nothing heavy at its top) gives ``HELP`` (one line for ``--backend``'s help),
    ``ROBOT`` (the catalogue's robot it serves; None: any, chosen with ``--robot``),
    ``add_arguments(group)`` (its own options, given only with this backend), ``check(args)``
    (ValueError naming a bad option, before anything opens) and ``hardware(args)`` (the
    ``Hardware`` to serve, not opened)."""

    name: str
    module: str

    def load(self) -> ModuleType:
        return importlib.import_module(self.module)


# Adding a robot's bridge: its folder's bridge_backend.py and one row here.
BRIDGE_BACKENDS = (
    BridgeBackend("sim", "lfp_baxter.drivers.zenoh_remote.bridge.sim_backend"),
    BridgeBackend("baxter", "lfp_baxter.drivers.baxter_ros.bridge_backend"),
    BridgeBackend("so101", "lfp_baxter.drivers.so101.bridge_backend"),
)
DEFAULT_BRIDGE_BACKEND = "sim"
_OPTIONS_ATTRIBUTE = "_bridge_backend_options"  # the parser's record of which option is whose


def add_bridge_arguments(parser: argparse.ArgumentParser) -> None:
    """``--backend``, ``--robot``, ``--camera`` and every backend's own options (a group each)."""
    modules = {b.name: b.load() for b in BRIDGE_BACKENDS}
    parser.add_argument("--backend", default=DEFAULT_BRIDGE_BACKEND, choices=tuple(modules),
                        help="what to serve: " + "; ".join(f"{name}: {m.HELP}" for name, m in modules.items()))
    parser.add_argument("--robot", default=None, metavar="NAME",
                        help="the robot of the catalogue served (robots/NAME/), for a backend that serves any: "
                             + ", ".join(f"--backend {n}" for n, m in modules.items() if m.ROBOT is None)
                             + f"; default {DEFAULT_ROBOT}")
    parser.add_argument("--camera", default=None, metavar="SPEC",
                        help="serve this camera's frames instead, read with OpenCV: usb:N (/dev/videoN) or "
                             "video:PATH, options ?resize=1 (to the workspace's size), &loop=1, &fps=F")
    owned = {}
    for name, module in modules.items():
        group = parser.add_argument_group(name, f"--backend {name} only")
        before = len(group._group_actions)  # argparse has no public list of a group's options
        module.add_arguments(group)
        owned[name] = tuple(group._group_actions[before:])
    parser.set_defaults(**{_OPTIONS_ATTRIBUTE: owned})


def check_bridge_arguments(args: argparse.Namespace) -> None:
    """ValueError naming the first option that does not fit ``args.backend``, the robot the
    catalogue lacks, the camera spec that does not parse or the envelope that cannot be built for
    the robot served (``args.envelope``, ``args.no_envelope``): before anything is opened."""
    for name, actions in getattr(args, _OPTIONS_ATTRIBUTE).items():
        given = [a.option_strings[0] for a in actions if name != args.backend and getattr(args, a.dest) != a.default]
        if given:
            raise ValueError(f"{', '.join(given)}: for --backend {name}, not {args.backend}")
    module = _backend(args.backend).load()
    if args.robot is not None:
        load_robot(args.robot)  # ValueError naming the catalogue's robots
        if module.ROBOT is not None and args.robot != module.ROBOT:
            raise ValueError(f"--backend {args.backend} serves the {module.ROBOT} only; --robot {args.robot} is for "
                             "a backend that serves any robot of the catalogue ("
                             + ", ".join(b.name for b in BRIDGE_BACKENDS if b.load().ROBOT is None) + ")")
    if args.camera is not None:
        from lfp_baxter.drivers.cameras.registry import parse_camera_spec

        parse_camera_spec(args.camera)
    module.check(args)
    if not args.no_envelope:
        from lfp_baxter.drivers.zenoh_remote.wire.envelope import load_envelope
        from lfp_baxter.robots.safety_envelope import DEFAULT_ENVELOPE_FILE

        load_envelope(load_robot(bridge_robot(args)), args.envelope or DEFAULT_ENVELOPE_FILE)


def bridge_robot(args: argparse.Namespace) -> str:
    """The catalogue's name of the robot ``args`` serve."""
    return _backend(args.backend).load().ROBOT or args.robot or DEFAULT_ROBOT


def bridge_for(args: argparse.Namespace, recorder=None):
    """The bridge (not started) ``lfp bridge``'s ``args`` ask for, once ``check_bridge_arguments``
    passed: the backend's hardware (not opened) on Zenoh (``args.port`` or ``args.zenoh_config``),
    held to ``args.envelope`` (default: the lab's; none with ``args.no_envelope``)."""
    from lfp_baxter.drivers.zenoh_remote.bridge.server import Bridge

    envelope = {"envelope": None} if args.no_envelope else {} if args.envelope is None else {"envelope": args.envelope}
    return Bridge(_backend(args.backend).load().hardware(args), robot_id=args.robot_id, port=args.port,
                  config=args.zenoh_config, recorder=recorder, **envelope)


def _backend(name: str) -> BridgeBackend:
    for backend in BRIDGE_BACKENDS:
        if backend.name == name:
            return backend
    raise ValueError(f"unknown bridge backend {name!r}; known: {', '.join(b.name for b in BRIDGE_BACKENDS)}")
