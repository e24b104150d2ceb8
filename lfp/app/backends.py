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
    "add_bridge_arguments",
    "baxter_sim_arguments",
    "bridge_url_check",
    "calibrate",
    "check_bridge_arguments",
    "conformance_checks",
    "conformance_table_header",
    "describe_perturbation",
    "open_driver",
    "perturbation_names",
    "random_room",
    "run_baxter_sim",
    "room_perturbation",
    "run_bridge_conformance",
    "serve_bridge",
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
def add_bridge_arguments(parser: argparse.ArgumentParser) -> None:
    """``lfp bridge``'s ``--backend``, ``--robot``, ``--camera`` and each backend's own options
    (``lfp_baxter.drivers.registry.BRIDGE_BACKENDS``)."""
    from lfp_baxter.drivers.registry import add_bridge_arguments as add

    add(parser)


def check_bridge_arguments(args: argparse.Namespace) -> None:
    """ValueError naming the option, robot, camera spec or envelope that does not fit, before
    anything is opened."""
    from lfp_baxter.drivers.registry import check_bridge_arguments as check

    check(args)


def serve_bridge(args: argparse.Namespace, recorder: RobotRecorder | None, on_ready: Callable[[], None]) -> None:
    """Serve the robot ``args`` name over Zenoh until stopped; ``on_ready()`` once it listens."""
    from lfp_baxter.drivers.registry import bridge_for

    _serve(bridge_for(args, recorder), on_ready)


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
