"""The composition root of the learning side: the one module of ``lfp/`` that reaches the backends
(``drivers/``, ``calibration/``, ``robots/``).

Every function imports its backend inside itself, when called: importing this module (or any of
``lfp/``) loads no simulator, transport or calibration code. Each is a thin call of the backend's
own API; the rest of ``lfp/`` gets drivers, plain data and callables from here.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from lfp_baxter.core.driver_spec import DriverSpec

if TYPE_CHECKING:
    import argparse

    from lfp_baxter.core.recording import RobotRecorder

__all__ = [
    "baxter_sim_arguments",
    "bridge_url_check",
    "camera_spec_check",
    "calibrate",
    "conformance_checks",
    "conformance_table_header",
    "describe_perturbation",
    "open_driver",
    "perturbation_names",
    "random_room",
    "run_baxter_sim",
    "room_perturbation",
    "run_bridge_conformance",
    "serve_baxter_bridge",
    "serve_sim_bridge",
    "serve_so101_bridge",
]


# -- robots ------------------------------------------------------------------------------------
def open_driver(spec: str | DriverSpec = "sim", calibration_dir: str | Path | None = None,
                operator: Callable[[str], None] | None = None):
    """A configured (not yet connected) driver for ``spec`` (``lfp_baxter.core.driver_spec``); ValueError
    for a bad spec. ``calibration_dir``: a camera calibration written by ``lfp calibrate``;
    ``operator``: asked when a real robot needs a person."""
    from lfp_baxter.drivers.registry import open_driver as registry_open

    return registry_open(spec, calibration_dir, operator)


# -- the simulated world -----------------------------------------------------------------------
def perturbation_names() -> list[str]:
    """The named perturbations of the simulated world (``sim+perturb=NAME``), in the sim's order."""
    from lfp_baxter.drivers.mujoco_sim.perturbations import PERTURBATIONS

    return list(PERTURBATIONS)


def describe_perturbation(text: str) -> dict:
    """A perturbation (a name, ``KIND=VALUE`` or several joined by ``,``) as plain data: its name,
    description, the cells it covers, whether it needs a fresh calibration and new
    demonstrations. ValueError naming what is known for an unknown one."""
    from lfp_baxter.drivers.mujoco_sim.perturbations import get_perturbation

    return get_perturbation(text).summary()


def random_room(seed: int, episode: str) -> dict:
    """The room ``episode`` is recorded in under room seed ``seed`` (plain data); ValueError for a
    bad seed."""
    from lfp_baxter.drivers.mujoco_sim.rooms import random_room as draw

    return draw(seed, episode)


def room_perturbation(room: dict) -> str:
    """A room of :func:`random_room` as a perturbation's text (``sim+perturb=TEXT``)."""
    from lfp_baxter.drivers.mujoco_sim.rooms import room_perturbation as as_text

    return as_text(room)


# -- camera calibration ------------------------------------------------------------------------
def calibrate(args: argparse.Namespace) -> int:
    """``lfp calibrate`` with its parsed options; the exit status."""
    from lfp_baxter.calibration.camera.command import run_calibrate
    from lfp_baxter.drivers.registry import open_driver as registry_open

    return run_calibrate(args, registry_open)


# -- Zenoh bridges -----------------------------------------------------------------------------
def serve_sim_bridge(robot_id: str, port: int, config: Path | None, realtime_factor: float,
                     recorder: RobotRecorder | None, on_ready: Callable[[], None], camera: str | None = None,
                     envelope: Path | None = None, no_envelope: bool = False, robot: str | None = None) -> None:
    """Serve the MuJoCo simulation over Zenoh until stopped; ``on_ready()`` once it listens.
    ``camera``: a camera spec whose frames are served instead of the sim's renders;
    ``envelope``: the safety envelope's file (default: robots/safety_envelope.toml; ``no_envelope``:
    none); ``robot``: the robot of the catalogue simulated (default: the catalogue's default)."""
    from lfp_baxter.drivers.zenoh_remote.bridge.serve_sim import sim_bridge

    _serve(sim_bridge(robot_id, port, realtime_factor=realtime_factor, config=config, recorder=recorder,
                      camera=camera, **_envelope_argument(envelope, no_envelope), **_robot_argument(robot)),
           on_ready)


def serve_baxter_bridge(robot_id: str, port: int, config: Path | None, camera_topic: str | None,
                        recorder: RobotRecorder | None, on_ready: Callable[[], None], camera: str | None = None,
                        envelope: Path | None = None, no_envelope: bool = False) -> None:
    """Serve a Baxter over ROS 1 (the master ``ROS_MASTER_URI`` names) over Zenoh until stopped.
    Its camera: the ROS image topic ``camera_topic``, or a camera spec ``camera`` (``usb:0``,
    ``video:PATH``) read by OpenCV on the bridge's machine; ``envelope``: the safety envelope's
    file (default: robots/safety_envelope.toml)."""
    from lfp_baxter.drivers.baxter_ros.hardware import BaxterRosConfig
    from lfp_baxter.drivers.baxter_ros.stand_in.extras import BaxterWithStandInExtras
    from lfp_baxter.drivers.baxter_ros.topics import BaxterTopics
    from lfp_baxter.drivers.cameras.camera_override import with_camera
    from lfp_baxter.drivers.zenoh_remote.bridge.server import Bridge

    topics = BaxterTopics(camera=camera_topic) if camera_topic else BaxterTopics()
    # The stand-in's extras (the puck reset, the empty table) where the robot is the stand-in; none on a Baxter.
    hardware = with_camera(BaxterWithStandInExtras(BaxterRosConfig(topics=topics)), camera)
    _serve(Bridge(hardware, robot_id=robot_id, port=port, config=config, recorder=recorder,
                  **_envelope_argument(envelope, no_envelope)), on_ready)


def serve_so101_bridge(robot_id: str, port: int, config: Path | None, serial: str | None, calibration: Path | None,
                       camera: str | None, stand_in: bool, recorder: RobotRecorder | None,
                       on_ready: Callable[[], None], envelope: Path | None = None, no_envelope: bool = False) -> None:
    """Serve an SO-101 over its servo bus ``serial`` (its ``calibration`` file, the camera spec
    ``camera``) over Zenoh until stopped; ``stand_in``: the sim-backed stand-in started here
    instead (its pty, calibration and camera unless given)."""
    from lfp_baxter.drivers.so101.serve import so101_hardware
    from lfp_baxter.drivers.zenoh_remote.bridge.server import Bridge

    hardware = so101_hardware(serial, calibration, camera, stand_in=stand_in)
    _serve(Bridge(hardware, robot_id=robot_id, port=port, config=config, recorder=recorder,
                  **_envelope_argument(envelope, no_envelope)), on_ready)


def _envelope_argument(envelope: Path | None, no_envelope: bool = False) -> dict:
    """The bridge's envelope argument: none, the file named, or the bridge's default."""
    if no_envelope:
        return {"envelope": None}
    return {} if envelope is None else {"envelope": envelope}


def _robot_argument(robot: str | None) -> dict:
    return {} if robot is None else {"robot": robot}


def robot_check(name: str) -> None:
    """ValueError naming the catalogue's robots for a robot name it lacks."""
    from lfp_baxter.robots.description import load_robot

    load_robot(name)


def envelope_check(path: Path | None, robot: str | None = None) -> None:
    """Load the safety envelope of ``path`` (default: the lab's) for ``robot`` (default: the
    catalogue's default): ValueError / FileNotFoundError saying what is wrong (a robot without
    a collision model included), before anything is opened."""
    from lfp_baxter.drivers.zenoh_remote.wire.envelope import load_envelope
    from lfp_baxter.robots.description import load_robot
    from lfp_baxter.robots.safety_envelope import DEFAULT_ENVELOPE_FILE

    load_envelope(load_robot(robot) if robot else load_robot(), path or DEFAULT_ENVELOPE_FILE)


def _serve(bridge, on_ready: Callable[[], None]) -> None:
    """Serve ``bridge`` until stopped, ``on_ready()`` once it listens; its hardware closed after."""
    try:
        with bridge:
            on_ready()
            bridge.serve_forever()
    finally:
        bridge.hardware.close()


def baxter_sim_arguments(parser: argparse.ArgumentParser) -> None:
    """``lfp baxter-sim``'s options (the stand-in's own)."""
    from lfp_baxter.drivers.baxter_ros.stand_in.cli import add_arguments

    add_arguments(parser)


def run_baxter_sim(args: argparse.Namespace) -> int:
    """Run the Baxter stand-in until stopped."""
    from lfp_baxter.drivers.baxter_ros.stand_in.cli import run

    return run(args)


def camera_spec_check(spec: str) -> None:
    """ValueError for a camera spec (``--camera``) that does not parse."""
    from lfp_baxter.drivers.cameras.registry import parse_camera_spec

    parse_camera_spec(spec)


def bridge_url_check(url: str) -> None:
    """ValueError for a bridge URL the conformance checks cannot use."""
    from lfp_baxter.drivers.zenoh_remote.conformance import parse_bridge_url

    parse_bridge_url(url)


def conformance_checks() -> tuple[tuple[str, ...], tuple[str, ...], tuple[str, ...]]:
    """The conformance checks by name, in order: all of them, those that move the arm, those
    that close and open the gripper."""
    from lfp_baxter.drivers.zenoh_remote.conformance import CHECK_NAMES, GRIPPER_CHECKS, MOTION_CHECKS

    return tuple(CHECK_NAMES), tuple(MOTION_CHECKS), tuple(GRIPPER_CHECKS)


def conformance_table_header() -> str:
    from lfp_baxter.drivers.zenoh_remote.conformance import table_header

    return table_header()


def run_bridge_conformance(url: str, motion: bool, gripper: bool, connect_timeout_s: float,
                           on_row: Callable[[str], None]) -> list:
    """Run the conformance checks against the bridge at ``url``; ``on_row`` gets each result's
    table row as it is known. The results (``name``, ``passed``, ``to_dict()``), in order."""
    from lfp_baxter.drivers.zenoh_remote.conformance import Settings, format_row, run_conformance

    return run_conformance(url, motion=motion, gripper=gripper, settings=Settings(connect_timeout_s=connect_timeout_s),
                           progress=lambda result: on_row(format_row(result)))
